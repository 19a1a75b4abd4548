"""The parameter pytree of one aircraft: point masses, surfaces, propellers and engines,
jets and thrusters (docs/model.md, sections 2-4)."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._validation import InputError, as_array, concrete_jit, is_concrete, require_positive
from .engine import ENGINE_CLASSES
from .jet import Jet
from .mass import MassProperties, _mass_properties
from .thruster import Thruster

__all__ = ["Aircraft"]


def _n_leading(tree) -> int:
    if tree is None:
        return 0
    return int(jax.tree.leaves(tree)[0].shape[0])


class Aircraft(eqx.Module):
    """Parameters of one aircraft. Every coefficient is an array leaf (so it can take a
    gradient); names and counts are static. (docs/model.md, sections 1-4).

    Fields:

    - `masses`: ``(N,)`` kg, point masses.
    - `mass_positions_b`: ``(N, 3)`` m, their positions in body axes (FRD) from the
      reference point.
    - `surfaces`: a stacked :class:`flightjax.Surface` (leaves with a leading
      ``(n_surfaces,)`` axis), or None.
    - `propellers`: a stacked :class:`flightjax.Propeller` (leading ``(n_propellers,)``
      axis), or None.
    - `engines`: a stack of one engine class (:class:`flightjax.PistonEngine`, or YASim's
      :class:`flightjax.YasimPistonEngine`, :class:`flightjax.YasimTurbineEngine`,
      :class:`flightjax.YasimElectricEngine`), one per propeller, or None.
    - `jets`: a stacked :class:`flightjax.Jet` (leading ``(n_jets,)`` axis), or None.
    - `thrusters`: a stacked :class:`flightjax.Thruster`, or None.
    - `inertia_offset_b`: ``(3, 3)`` kg m^2, symmetric, added to the point masses'
      inertia tensor about the CG (docs/model.md, equation 2.2a), or None (0): an inertia
      that point masses do not give (a YASim aircraft flies with YASim's tensor, which
      positive point masses cannot always reproduce).
    - `control_map`: a :class:`flightjax._physics.control_map.ControlMap` (how the
      controls move flaps, slats, spoilers and thrusters: a YASim aircraft), or None
      (the controls act through ``Surface.control_gain`` and on every propeller).
    - `reference_area` (m^2), `reference_chord` (m), `reference_span` (m): the reference
      geometry for aerodynamic coefficients (CL, CD, Cm).
    - `mass_names`, `surface_names`, `propeller_names`, `jet_names`, `thruster_names`:
      static tuples of names.

    The mass properties (CG, inertia and its inverse) are derived from `masses` by
    :meth:`mass_properties`; :func:`flightjax.simulate` computes them once per rollout, so
    gradients with respect to masses and positions flow through them.
    """

    masses: jnp.ndarray
    mass_positions_b: jnp.ndarray
    surfaces: Any = None
    propellers: Any = None
    engines: Any = None
    control_map: Any = None
    inertia_offset_b: Any = None
    reference_area: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    reference_chord: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    reference_span: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    mass_names: tuple[str, ...] = eqx.field(static=True, default=())
    surface_names: tuple[str, ...] = eqx.field(static=True, default=())
    propeller_names: tuple[str, ...] = eqx.field(static=True, default=())
    jets: Any = None
    thrusters: Any = None
    jet_names: tuple[str, ...] = eqx.field(static=True, default=())
    thruster_names: tuple[str, ...] = eqx.field(static=True, default=())

    @classmethod
    def from_masses(cls, masses, positions_b, *, names=None, **kwargs) -> Aircraft:
        """An aircraft made of point masses only (it falls under gravity and spins
        torque-free); add surfaces and propellers with :meth:`replace` or the other
        constructors.

        **Arguments:**

        - `masses`: ``(N,)`` kg, each > 0.
        - `positions_b`: ``(N, 3)`` m, body axes from the reference point.
        - `names`: optional ``N`` names of the masses (for error messages and reports).
        - `kwargs`: other fields (`surfaces`, `propellers`, ...).

        Raises :class:`flightjax.InputError` naming the field for non-positive masses,
        non-finite positions, mismatched shapes, or masses that all lie on one line (the
        inertia tensor is then singular and the rotation undefined).
        """
        masses = as_array("masses", masses, (None,))
        positions_b = as_array("positions_b", positions_b, (masses.shape[0], 3))
        require_positive("masses", masses)
        if masses.shape[0] == 0:
            raise InputError("masses: an aircraft needs at least one mass, got none")
        if names is None:
            names = tuple(f"mass{i}" for i in range(masses.shape[0]))
        return cls(masses=masses, mass_positions_b=positions_b, mass_names=tuple(names),
                   **kwargs).checked()

    def checked(self) -> Aircraft:
        """Validate the whole aircraft (concrete values only) and return it."""
        if is_concrete(self.masses) and is_concrete(self.mass_positions_b):
            mp = concrete_jit(_mass_properties, self.masses, self.mass_positions_b,
                              self.inertia_offset_b)
            inertia = np.asarray(mp.inertia_b, dtype=float)
            if not np.all(np.isfinite(inertia)):
                raise InputError(
                    "masses: the inertia tensor is not finite (it overflowed: masses or "
                    f"positions too large for {np.asarray(mp.inertia_b).dtype.name})")
            eig = np.linalg.eigvalsh(inertia)
            if not eig[0] > 1e-9 * max(eig[-1], 1e-300):
                raise InputError(
                    "masses: the inertia tensor is singular (principal moments "
                    f"{np.array2string(eig, precision=4)} kg m^2): the masses lie on a line "
                    "or a point; add masses off that line"
                )
        for field, names in (("surfaces", self.surface_names),
                             ("propellers", self.propeller_names),
                             ("jets", self.jet_names), ("thrusters", self.thruster_names)):
            n = _n_leading(getattr(self, field))
            if names and len(names) != n:
                raise InputError(f"{field}: {n} entries but {len(names)} names")
        for field, cls in (("jets", Jet), ("thrusters", Thruster)):
            value = getattr(self, field)
            if value is not None and not isinstance(value, cls):
                raise InputError(f"{field}: expected a stacked {cls.__name__} "
                                 f"({cls.__name__}.stack), got {type(value).__name__}")
        if self.engines is not None and not isinstance(self.engines, ENGINE_CLASSES):
            raise InputError(
                "engines: all propellers of an aircraft use one engine class, stacked "
                f"(stack_engines); got {type(self.engines).__name__}")
        if _n_leading(self.engines) not in (0, self.n_propellers):
            raise InputError(
                f"engines: need one engine per propeller ({self.n_propellers}), "
                f"got {_n_leading(self.engines)}"
            )
        return self

    @property
    def n_masses(self) -> int:
        """Number of point masses (the length of ``masses``)."""
        return int(self.masses.shape[-1])

    @property
    def n_surfaces(self) -> int:
        """Number of aerodynamic surfaces (the stack's leading axis; 0 without)."""
        return _n_leading(self.surfaces)

    @property
    def n_propellers(self) -> int:
        """Number of propellers (the stack's leading axis; 0 without)."""
        return _n_leading(self.propellers)

    @property
    def n_jets(self) -> int:
        """Number of jets (the stack's leading axis; 0 without)."""
        return _n_leading(self.jets)

    @property
    def n_thrusters(self) -> int:
        """Number of thrusters (the stack's leading axis; 0 without)."""
        return _n_leading(self.thrusters)

    def mass_properties(self) -> MassProperties:
        """Total mass, CG, inertia about the CG and its inverse (body axes); see
        :func:`flightjax.mass_properties`."""
        return _mass_properties(self.masses, self.mass_positions_b, self.inertia_offset_b)

    def with_mass_properties(self, mass=None, inertia_b=None) -> Aircraft:
        """A copy with a measured total mass and inertia (weight and balance), the CG kept.
        (docs/model.md, equations 2.1-2.2a)

        **Arguments:**

        - `mass`: ``()`` kg, > 0: every point mass is scaled by ``mass / total``, so the CG
          stays where it is; default the present total.
        - `inertia_b`: ``(3, 3)`` kg m^2, symmetric, about the CG in body axes (FRD; the
          off-diagonal entries are the tensor's, ``-I_xz`` for the product ``I_xz``):
          `inertia_offset_b` becomes the difference from the (scaled) point masses' tensor;
          default: the point masses' tensor scaled with them, the offset scaled too.

        Raises :class:`flightjax.InputError` naming the argument for a mass that is not a
        finite number > 0, or an inertia that is not a finite symmetric ``(3, 3)`` tensor
        with positive principal moments.
        """
        total = jnp.sum(self.masses)
        scale = 1.0
        if mass is not None:
            mass = as_array("mass", mass, ())
            require_positive("mass", mass)
            scale = mass / total
        masses = self.masses * scale
        offset = self.inertia_offset_b
        if inertia_b is None:
            offset = None if offset is None else offset * scale
        else:
            inertia_b = as_array("inertia_b", inertia_b, (3, 3))
            if is_concrete(inertia_b):
                i = np.asarray(inertia_b, dtype=float)
                if not np.allclose(i, i.T, rtol=1e-9, atol=1e-9 * np.abs(i).max()):
                    raise InputError(f"inertia_b: must be symmetric, got {i.tolist()}")
                eig = np.linalg.eigvalsh(i)
                if not eig[0] > 0:
                    raise InputError("inertia_b: principal moments must be > 0, got "
                                     f"{np.array2string(eig, precision=4)} kg m^2")
            offset = inertia_b - _mass_properties(masses, self.mass_positions_b,
                                                  None).inertia_b
        return self.replace(masses=masses, inertia_offset_b=offset)

    def replace(self, **changes) -> Aircraft:
        """A copy with some fields replaced, validated."""
        fields = {k: getattr(self, k) for k in self.__dataclass_fields__}
        fields.update(changes)
        return type(self)(**fields).checked()
