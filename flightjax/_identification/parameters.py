"""Choosing which coefficients of an :class:`Aircraft` to fit, by name pattern.

Every scalar coefficient has a name: ``<surface>.<field>[k]`` (``wing[2].left.c0``,
``htail[0].right.stall_peak[1]``), ``<propeller>.<field>`` (``prop.J0``; the hub's
``prop.position_b[k]``, m: the thrust line),
``<propeller>.engine.<field>``, ``<jet>.<field>`` (``thrust``, ``afterburner``,
``exhaust_speed``, ``position_b[k]``), ``<thruster>.<field>`` (``thrust``,
``position_b[k]``), ``<mass>.mass`` and ``<mass>.position[k]``; a surface off
the centreline also has ``<surface>.dihedral`` (rad), the angle its normal is tilted
inboard about the body x axis (docs/model.md, equation 3.17). A pattern
selects names with ``*`` (any text) and ``?`` (one character); everything else, brackets
included, is literal. A pattern without a component index (``wing*.stall_peak``) selects
every component.

A :class:`ParameterSpace` maps a small vector ``theta`` to an aircraft. Each pattern is one
*group*; by default a group shares one parameter (a common scale factor: "every wing
segment's ``c0`` times ``exp(theta_g)``"), which is what flight data can identify;
``shared=False`` gives one parameter per selected coefficient. Positive coefficients are
fitted in log space (they stay positive), control gains as scale factors too (so a shared
factor keeps the left and right ailerons antisymmetric), signed offsets (``cz0``,
positions, dihedral angles) and the slipstream coefficients (``htail*.slipstream``, which
start at 0; selecting one turns the term on, docs/model.md, section 3.10; and
``htail*.control_slipstream``, the slipstream of the control deflection alone, equation
3.16a, turned on for the selected surfaces) additively, and
``eta_c`` through a logit (it stays in (0, 1)); the rate factors (``htail*.rate_factor``,
docs/model.md, section 3.12) as scale factors from 1, selecting one turns their term on.
Two of YASim's surface terms (docs/model.md, section 3.8) can be fitted on any aircraft:
``induced``, the share of the normal force's drag that YASim's "induced drag" term removes
(an offset from 0, kept >= 0), and ``cx``, the chordwise drag's scale (a factor from 1);
selecting either turns on the extended law, which at their neutral values is the note's.
A shared dihedral offset turns the left and right panels of a wing by the same angle in
mirror image (the aircraft stays symmetric).
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._physics.aircraft import Aircraft
from .._physics.rotations import axis_angle_matrix
from .._validation import InputError

__all__ = ["Param", "ParameterSpace", "coefficient_names"]

# field -> transform; fields not listed cannot be fitted
_SURFACE = {"c0": "log", "cz": "log", "cz0": "offset", "stall_alpha": "log",
            "stall_width": "log", "stall_peak": "log", "control_gain": "log",
            "position_b": "offset", "slipstream": "offset", "rate_factor": "log",
            "induced": "offset", "cx": "log", "control_slipstream": "offset"}
_PROPELLER = {"J0": "log", "F0": "log", "eta_c": "logit", "radius": "log",
              "inertia": "log", "governor_gain": "log", "position_b": "offset"}
#: YASim's jets and thrusters (docs/model.md, sections 4.8, 4.9): the thrusts and the jet's
#: exhaust speed scale, the points where they act move
_JET = {"thrust": "log", "afterburner": "log", "exhaust_speed": "log", "position_b": "offset"}
_THRUSTER = {"thrust": "log", "position_b": "offset"}
_ENGINE = {"power_sl": "log", "omega_stall": "log", "idle_fraction": "offset",
           "friction": "offset"}
# by engine class (docs/model.md, section 4.7): YASim's engines' coefficients
_ENGINES = {
    "PistonEngine": _ENGINE,
    "YasimPistonEngine": {"power": "log", "omega_rated": "log", "min_throttle": "offset",
                          "turbo_mul": "log", "wastegate_mp": "log", "rho_rated": "log",
                          "throttle_slopes": "log", "friction": "offset"},
    "YasimTurbineEngine": {"power": "log", "omega_rated": "log", "density_rated": "log",
                           "flat_rating": "log", "n2_low_idle": "offset",
                           "n2_high_idle": "offset", "n2_max": "offset"},
    "YasimElectricEngine": {"voltage": "log", "kv": "log", "resistance": "log"},
}


#: (lo, hi) of the offset-fitted coefficients whose loaders accept only a range (the
#: others are unbounded): a fit keeps them inside it, so that the fitted aircraft's saved
#: config loads. An open end (``idle_fraction < 1``, YASim's ``min_throttle < 1``) is held
#: 1e-9 inside.
_VALID = {"slipstream": (0.0, np.inf), "control_slipstream": (0.0, np.inf),
          "induced": (0.0, np.inf), "friction": (0.0, np.inf),
          "idle_fraction": (-np.inf, 1.0 - 1e-9), "min_throttle": (-np.inf, 1.0 - 1e-9)}


@dataclass(frozen=True)
class Param:
    """A fit selection: `pattern` (see the module docstring), `shared` (one parameter for
    the whole group), optional `bounds` (lo, hi) on the coefficient's value, and an optional
    Gaussian `prior` (mean, std) on the coefficient's value (used in the loss)."""

    pattern: str
    shared: bool = True
    bounds: tuple[float, float] | None = None
    prior: tuple[float, float] | None = None


def _regex(pattern: str) -> re.Pattern:
    out = "".join(".*" if c == "*" else "." if c == "?" else re.escape(c) for c in pattern)
    return re.compile(out + r"\Z")


def _entries(aircraft: Aircraft):
    """(name, field path, index, transform) of every fittable scalar coefficient."""
    out = []

    def add(prefix, leaf_path, leaf, names, table):
        for field, transform in table.items():
            a = np.asarray(getattr(leaf, field))
            if field == "throttle_slopes" and a.shape[-1] == 1:
                continue  # YASim's line (equation 4.27): one slope shapes nothing
            for i, name in enumerate(names):
                sub = a[i]
                if sub.ndim == 0:
                    out.append((f"{name}.{field}", (*leaf_path, field), (i,), transform))
                else:
                    for k in range(sub.shape[0]):
                        out.append((f"{name}.{field}[{k}]", (*leaf_path, field), (i, k),
                                    transform))

    if aircraft.surfaces is not None:
        add("", ("surfaces",), aircraft.surfaces, aircraft.surface_names, _SURFACE)
        sides = _sides(aircraft.surfaces)
        for i, name in enumerate(aircraft.surface_names):
            if sides[i]:
                out.append((f"{name}.dihedral", _AXES, (i,), "offset"))
    if aircraft.propellers is not None:
        add("", ("propellers",), aircraft.propellers, aircraft.propeller_names, _PROPELLER)
    if aircraft.engines is not None:
        add("", ("engines",), aircraft.engines,
            [f"{n}.engine" for n in aircraft.propeller_names],
            _ENGINES[type(aircraft.engines).__name__])
    if aircraft.jets is not None:
        add("", ("jets",), aircraft.jets, aircraft.jet_names, _JET)
    if aircraft.thrusters is not None:
        add("", ("thrusters",), aircraft.thrusters, aircraft.thruster_names, _THRUSTER)
    for i, name in enumerate(aircraft.mass_names):
        out.append((f"{name}.mass", ("masses",), (i,), "log"))
        for k in range(3):
            out.append((f"{name}.position[{k}]", ("mass_positions_b",), (i, k), "offset"))
    return out


#: The leaf that a surface's ``dihedral`` turns (equation 3.17).
_AXES = ("surfaces", "axes_b")


def _sides(surfaces) -> np.ndarray:
    """``(n,)`` +1 for a surface right of the centreline, -1 left, 0 on it (no dihedral)."""
    y = np.asarray(surfaces.position_b)[:, 1]
    return np.where(np.abs(y) > 1e-9, np.sign(y), 0.0)


def dihedral_angles(surfaces) -> jax.Array:
    """``(n,)`` rad: each surface's dihedral, the tilt of its normal (the axes' z column)
    inboard about the body x axis, ``atan2(-side n_y, -n_z)`` (docs/model.md, equation
    3.17); 0 for a surface on the centreline."""
    side = _sides(surfaces)
    n = surfaces.axes_b[..., :, 2]
    return jnp.where(side != 0, jnp.arctan2(-side * n[:, 1], -n[:, 2]), 0.0)


def turn_dihedral(surfaces_axes_b, side, angle):
    """Axes ``(n, 3, 3)`` turned about the body x axis so that each surface's dihedral grows
    by `angle` ``(n,)`` rad: ``R_x(-side angle) R_s`` (equation 3.17)."""
    phi = -jnp.asarray(side) * angle
    x = jnp.array([1.0, 0.0, 0.0], dtype=surfaces_axes_b.dtype)
    rx = jax.vmap(lambda a: axis_angle_matrix(x, a))(phi)
    return jnp.einsum("nij,njk->nik", rx, surfaces_axes_b)


def coefficient_names(aircraft: Aircraft) -> list[str]:
    """The names of every coefficient that can be fitted."""
    return [e[0] for e in _entries(aircraft)]


def _get(tree, path):
    for p in path:
        tree = getattr(tree, p)
    return tree


class ParameterSpace:
    """``theta`` (p,) <-> an aircraft, for the selected coefficients.

    **Arguments:**

    - `aircraft`: the nominal :class:`Aircraft` (the start of a fit).
    - `selections`: patterns (str) or :class:`Param`.

    Attributes: `names` (one per parameter: the pattern for a shared group, else the
    coefficient's name), `transforms`, `members` (coefficient names of each parameter).
    """

    def __init__(self, aircraft: Aircraft, selections):
        sels = [Param(s) if isinstance(s, str) else s for s in selections]
        if not sels:
            raise InputError("fit: select at least one coefficient (e.g. 'wing*.c0')")
        entries = _entries(aircraft)
        self.aircraft = aircraft
        self.names, self.transforms, self.members, self.params = [], [], [], []
        assign: dict[int, int] = {}
        for sel in sels:
            rx = _regex(sel.pattern)
            hits = [j for j, e in enumerate(entries)
                    if rx.match(e[0]) or rx.match(re.sub(r"\[\d+\]\Z", "", e[0]))]
            if not hits:
                near = [e[0] for e in entries if sel.pattern.split(".")[-1].split("[")[0]
                        in e[0]][:6]
                hint = ("; a piston engine with YASim's straight throttle law has no slopes "
                        "to fit: give it K equal ones first (config: throttle_slopes = "
                        "[1.0, 1.0, 1.0, 1.0]; docs/model.md, equation 4.27)"
                        if "throttle_slopes" in sel.pattern else "")
                raise InputError(f"fit: pattern {sel.pattern!r} selects no coefficient"
                                 + (f"; names look like {', '.join(near)}" if near else "")
                                 + hint)
            taken = [j for j in hits if j in assign]
            if taken:
                raise InputError(f"fit: {entries[taken[0]][0]!r} is selected twice (by "
                                 f"{self.names[assign[taken[0]]]!r} and {sel.pattern!r})")
            kinds = {entries[j][3] for j in hits}
            if len(kinds) > 1:
                raise InputError(f"fit: pattern {sel.pattern!r} mixes coefficients fitted "
                                 f"differently ({', '.join(sorted(kinds))}); split it")
            groups = [hits] if sel.shared else [[j] for j in hits]
            for g in groups:
                for j in g:
                    assign[j] = len(self.names)
                self.names.append(sel.pattern if sel.shared else entries[g[0]][0])
                self.transforms.append(entries[g[0]][3])
                self.members.append([entries[j][0] for j in g])
                self.params.append(sel)
        # a selected coefficient of a term the surfaces do not evaluate turns the term on
        # (at the aircraft's coefficients the dynamics are unchanged), so that the fit can
        # move it: the slipstream (docs/model.md, section 3.10; 0 by default), YASim's
        # induced-drag factor and chordwise drag scale (the extended law of section 3.8;
        # 0 and 1), the rate factor (section 3.12; 1)
        from .._physics import surface as sf

        for flag, fields, turn_on in (("slipstream_term", ("slipstream",),
                                       sf.with_slipstream_term),
                                      ("extended", ("induced", "cx"), sf.with_yasim_terms),
                                      ("rate_term", ("rate_factor",), sf.with_rate_term)):
            if (aircraft.surfaces is not None and not getattr(aircraft.surfaces, flag)
                    and any(entries[j][1] in [("surfaces", f) for f in fields]
                            for j in assign)):
                aircraft = _set(aircraft, ("surfaces",), turn_on(aircraft.surfaces))
        # the control slipstream (equation 3.16a; 0 by default) is evaluated surface by
        # surface: a selected surface joins the ones that have it
        selected = {entries[j][2][0] for j in assign
                    if entries[j][1] == ("surfaces", "control_slipstream")}
        if selected and not selected <= set(aircraft.surfaces.control_slipstream_term):
            on = set(aircraft.surfaces.control_slipstream_term) | selected
            aircraft = _set(aircraft, ("surfaces",),
                            sf.with_control_slipstream_term(aircraft.surfaces, on))
        self.aircraft = aircraft
        # per leaf: the parameter index of each element (-1: not fitted)
        self._maps = {}
        for j, k in assign.items():
            _, path, idx, _ = entries[j]
            if path not in self._maps:
                self._maps[path] = np.full(np.shape(_get(aircraft, path)), -1, dtype=np.int32)
            self._maps[path][idx] = k
        self.size = len(self.names)

    def initial(self):
        """``theta`` of the nominal aircraft: zeros, shape (p,)."""
        return jnp.zeros(self.size, dtype=jnp.result_type(float))

    def apply(self, theta) -> Aircraft:
        """The aircraft for `theta` (differentiable; jit- and vmap-friendly)."""
        theta = jnp.asarray(theta)  # a float64 numpy theta becomes float32 without x64
        theta_ext = jnp.concatenate([theta, jnp.zeros(1, theta.dtype)])
        kind = np.array([{"log": 0, "offset": 1, "logit": 2}[t] for t in self.transforms]
                        + [1])
        ac = self.aircraft
        for path, m in self._maps.items():
            nominal = _get(self.aircraft, path)
            if path == _AXES:  # dihedral: one angle per surface turns its axes
                ac = _set(ac, path, turn_dihedral(nominal, _sides(self.aircraft.surfaces),
                                                  theta_ext[m[:, 0, 0]]))
                continue
            t = theta_ext[m]
            k = kind[m]
            logit_nom = jnp.log(nominal) - jnp.log1p(-jnp.minimum(nominal, 1 - 1e-12))
            value = jnp.where(k == 0, nominal * jnp.exp(t), jnp.where(
                k == 1, nominal + t, jax.nn.sigmoid(logit_nom + t)))
            value = jnp.where(m >= 0, value, nominal)
            ac = _set(ac, path, value)
        return ac

    def representatives(self) -> list[str]:
        """For each parameter, the member whose value :meth:`values` reports: the first
        one with a nonzero nominal value (a scale factor leaves zeros at zero, e.g. the
        aileron gain of an inboard segment), else the first."""
        return list(self._representatives)

    @functools.cached_property
    def _lookup(self) -> dict:
        """coefficient name -> (path, index) in the aircraft, computed once."""
        return {e[0]: (e[1], e[2]) for e in _entries(self.aircraft)}

    @functools.cached_property
    def _representatives(self) -> tuple[str, ...]:
        out = []
        for m in self.members:
            nonzero = [n for n in m if _value(self.aircraft, *self._lookup[n]) != 0.0]
            out.append(nonzero[0] if nonzero else m[0])
        return tuple(out)

    @functools.cached_property
    def nominal_values(self) -> np.ndarray:
        """``(p,)`` the representative values of the nominal aircraft (``theta = 0``),
        computed once (:meth:`values` builds the aircraft), eagerly even when first asked
        for inside a trace (the priors' residuals under ``jit``)."""
        with jax.ensure_compile_time_eval():
            return self.values(np.zeros(self.size))

    def values(self, theta) -> np.ndarray:
        """Representative coefficient value of each parameter, (p,) (see
        :meth:`representatives`)."""
        ac = self.apply(theta)
        return np.array([_value(ac, *self._lookup[n]) for n in self._representatives])

    def value_jacobian(self, theta, values=None) -> np.ndarray:
        """d(value)/d(theta) of each parameter's representative value (diagonal), (p,);
        `values`: :meth:`values` at `theta` if already computed."""
        v = self.values(theta) if values is None else np.asarray(values)
        t = np.asarray(theta)
        return np.array([val if tr == "log" else 1.0 if tr == "offset" else val * (1 - val)
                         for val, tr, _ in zip(v, self.transforms, t, strict=True)])

    def prior_residuals(self, theta):
        """Residuals ``(value - mean) / std`` of the parameters that carry a prior."""
        out = []
        for i, p in enumerate(self.params):
            if p.prior is not None:
                mean, std = p.prior
                nominal = self.nominal_values[i]
                tr = self.transforms[i]
                val = (nominal * jnp.exp(theta[i]) if tr == "log" else nominal + theta[i]
                       if tr == "offset" else jax.nn.sigmoid(
                           jnp.log(nominal / (1 - nominal)) + theta[i]))
                out.append((val - mean) / std)
        return jnp.stack(out) if out else jnp.zeros(0, dtype=jnp.result_type(float))

    def theta_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)``, each ``(p,)``: the parameters' bounds (on the values) in `theta`
        (-inf/inf where a parameter has none; logit parameters are bounded by their
        transform). An offset coefficient with a valid range (:data:`_VALID`: a
        slipstream coefficient or an engine friction >= 0, an idle fraction < 1) is kept
        inside it, every member of a shared group; bounds that reach outside it are an
        :class:`InputError`."""
        lo = np.full(self.size, -np.inf)
        hi = np.full(self.size, np.inf)
        nominal = self.nominal_values
        for i, p in enumerate(self.params):
            tr = self.transforms[i]
            valid = self._valid_range(i) if tr == "offset" else None
            if valid is not None:  # every member of the group inside the range
                v_lo, v_hi = valid
                nom = np.array([_value(self.aircraft, *self._lookup[n])
                                for n in self.members[i]])
                lo[i], hi[i] = float(np.max(v_lo - nom)), float(np.min(v_hi - nom))
            if p.bounds is None:
                continue
            a, b = p.bounds
            if valid is not None:
                if min(a, b) < v_lo or max(a, b) > v_hi:
                    raise InputError(
                        f"fit: bounds {p.bounds} of {p.pattern!r} reach outside the values "
                        f"its coefficient can take, [{v_lo:g}, {v_hi:g}] (a fitted aircraft "
                        "there would not load)")
            if tr == "log":  # a scale factor: the bounds' ratios to the value
                r = sorted((a / nominal[i], b / nominal[i])) if nominal[i] != 0 else (0, 0)
                if not r[1] > 0:
                    raise InputError(f"fit: bounds {p.bounds} of {p.pattern!r} do not include "
                                     f"a positive multiple of its value {nominal[i]:g} (a "
                                     "scale factor keeps the sign)")
                lo[i], hi[i] = np.log(max(r[0], 1e-300)), np.log(r[1])
            elif tr == "offset":
                lo[i], hi[i] = max(lo[i], a - nominal[i]), min(hi[i], b - nominal[i])
        return lo, hi

    def _valid_range(self, i):
        """``(lo, hi)``: the values parameter `i`'s coefficient can take (:data:`_VALID`),
        or None when any value loads."""
        return _VALID.get(self._lookup[self.members[i][0]][0][-1])

    def clip(self, theta):
        """Project `theta` into the parameters' bounds (on the values)."""
        lo, hi = self.theta_bounds()
        return jnp.clip(theta, lo, hi)


def _value(ac: Aircraft, path, idx) -> float:
    """The value of one named coefficient of `ac` (a dihedral angle for the axes)."""
    if path == _AXES:
        return float(dihedral_angles(ac.surfaces)[idx])
    return float(np.asarray(_get(ac, path))[idx])


def _set(ac: Aircraft, path, value) -> Aircraft:
    import equinox as eqx

    return eqx.tree_at(lambda a: _get(a, path), ac, value)
