"""Several flights as one batched pytree (a leading flight axis), for ``vmap`` over flights."""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import numpy as np

from .._physics.controls import Controls
from .._physics.state import State
from .._validation import InputError
from .flight_data import FlightData, Metadata

__all__ = ["FlightDataSet"]


class FlightDataSet(eqx.Module):
    """Equal-length flights stacked along a leading axis.

    Fields:

    - `flights`: a :class:`FlightData` whose leaves have shape ``(n_flights, n, ...)``
      (its own metadata is empty; it is not validated as one flight).
    - `metadata`: static tuple of each flight's :class:`Metadata`.
    - `names`: static tuple of names (file paths for :func:`flightjax.load_flights`).

    Build with :meth:`stack`. ``data_set[i]`` is flight ``i`` as a :class:`FlightData`;
    :meth:`initial_states` and :meth:`controls` give batched inputs for
    ``jax.vmap(lambda s, c: flightjax.simulate(aircraft, s, dt, n_steps, c))``.
    """

    flights: FlightData
    metadata: tuple[Metadata, ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)

    @classmethod
    def stack(cls, flights: Sequence[FlightData], *, dt=None, n_samples: int | None = None,
              channels: str = "same", names: Sequence[str] | None = None) -> FlightDataSet:
        """Stack flights into one data set.

        **Arguments:**

        - `flights`: one or more :class:`FlightData`.
        - `dt`: if given, resample each flight to a uniform grid of step `dt` (s) starting
          at its own ``t[0]`` (see :meth:`FlightData.resample`).
        - `n_samples`: keep the first `n_samples` samples of every flight (each must have
          that many); default the shortest flight's length.
        - `channels`: ``"same"`` (every flight must record the same channels, else an
          error naming the flight) or ``"common"`` (drop channels some flight lacks).
        - `names`: one name per flight; default ``flight_0``, ``flight_1``, ...

        **Returns:** a :class:`FlightDataSet`.
        """
        flights = list(flights)
        if not flights or not all(isinstance(f, FlightData) for f in flights):
            raise InputError("flights: must be a non-empty sequence of FlightData")
        if channels not in ("same", "common"):
            raise InputError(f"channels: must be 'same' or 'common', got {channels!r}")
        names = tuple(f"flight_{i}" for i in range(len(flights))) if names is None else tuple(
            str(n) for n in names)
        if len(names) != len(flights):
            raise InputError(f"names: expected {len(flights)} names, got {len(names)}")
        if dt is not None:
            flights = [f.resample(dt) for f in flights]
        present = [set(f.channels) for f in flights]
        common = set.intersection(*present)
        for i, p in enumerate(present):
            if p != common:
                if channels == "same":
                    raise InputError(
                        f"flights[{i}] ({names[i]}): records {', '.join(sorted(p - common))} "
                        f"which {names[0] if i else 'another flight'} lacks; pass "
                        f"channels='common' to drop channels not recorded in every flight")
                flights[i] = flights[i].replace(**{c: None for c in p - common})
        props = {f.n_propellers for f in flights}
        if len(props) > 1:
            raise InputError(f"flights: prop_omega has different propeller counts {sorted(props)}")
        shortest = min(f.n_samples for f in flights)
        n = shortest if n_samples is None else n_samples
        if not isinstance(n, int) or n < 1:
            raise InputError(f"n_samples: must be a positive integer, got {n!r}")
        for i, f in enumerate(flights):
            if f.n_samples < n:
                raise InputError(f"flights[{i}] ({names[i]}): has {f.n_samples} samples, "
                                 f"fewer than n_samples = {n}")
        meta = tuple(f.metadata for f in flights)
        bare = [f[:n].replace(metadata={}) for f in flights]
        batched = jax.tree.map(lambda *xs: np.stack(xs), *bare)
        return cls(flights=batched, metadata=meta, names=names)

    def __len__(self) -> int:
        return len(self.names)

    @property
    def n_samples(self) -> int:
        """Samples per flight."""
        return int(np.shape(self.flights.t)[1])

    @property
    def channels(self) -> tuple[str, ...]:
        """Channels recorded in every flight."""
        return self.flights.channels

    def __getitem__(self, i: int) -> FlightData:
        """Flight `i` (with its metadata), validated."""
        if not isinstance(i, int | np.integer) or not -len(self) <= i < len(self):
            raise InputError(f"index: must be an integer in [0, {len(self)}), got {i!r}")
        arrays = {k: np.asarray(v)[i] for k, v in self.flights.arrays().items()}
        return FlightData(**arrays, metadata=self.metadata[i])

    def initial_states(self, prop_omega=None) -> State:
        """A batched :class:`flightjax.State` (leaves ``(n_flights, ...)``): each flight's
        state at its ``t[0]``; `prop_omega` as in :meth:`FlightData.initial_state`."""
        return jax.vmap(lambda f: f.initial_state(prop_omega=prop_omega))(self.flights)

    def controls(self, n_steps: int | None = None, **defaults) -> Controls:
        """A batched :class:`flightjax.Controls`: recorded fields ``(n_flights, n_steps)``,
        defaults broadcast; arguments as in :meth:`FlightData.controls`."""
        n_steps = self.n_samples - 1 if n_steps is None else n_steps
        self[0].controls(n_steps, **defaults)  # validates the arguments, concretely
        return jax.vmap(lambda f: f.controls(n_steps, **defaults))(self.flights)
