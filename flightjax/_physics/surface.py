"""Aerodynamic surfaces: the flat-plate-with-stall force model (docs/model.md, section 3).

A :class:`Surface` is a small pytree of coefficient arrays (position, orientation, drag and
lift scales, stall shape, control gains). The force law is written once, in the kernel
layout (:mod:`.layout`: components first, lanes last), and serves one surface, the stack
of one aircraft and a batch of aircraft alike:

1. :func:`prepare_surfaces` turns a stack (or a batch of stacks) into
   :class:`SurfaceCoefficients`, computing what depends only on the coefficients once per
   rollout;
2. :func:`surface_frames` deflects the surfaces by the control inputs (once per step);
3. :func:`surface_air_loads` maps the body's air velocity and rates to every surface's
   air velocity, evaluates the force law (:func:`surface_force_s`, with the stall factor
   :func:`stall_factor_s`) and sums forces and moments about the CG.

:func:`stall_factor`, :func:`deflected_axes`, :func:`surface_force` and
:func:`surface_loads` are the same kernels for one surface or one aircraft, with the
public layout. Every kernel is branch-free and has finite gradients everywhere, including
zero wind, edgewise flow and the stall boundaries (double-where pattern, docs/model.md,
section 7).

Frames: ``_b`` body FRD (x forward, y right, z down); ``_s`` surface (x along the chord
towards the leading edge, y along the span, z the symmetry axis, "up").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.ad_checkpoint import checkpoint_name

from .. import _validation as val
from .controls import SURFACE_CHANNELS
from .layout import keep, to_kernel, total, where
from .linalg import cross
from .rotations import axis_angle_matrix

__all__ = ["Surface", "YASIM_TERMS", "SurfaceCoefficients", "SurfaceFrames", "prepare_surfaces",
           "surface_frames", "stall_factor_s", "surface_force_s", "surface_air_loads",
           "stall_factor", "deflected_axes", "surface_force", "surface_loads",
           "CONTROL_CHANNELS", "with_control_slipstream_term", "ControlIncrements",
           "expand_actuators"]

#: Order of the control inputs that ``Surface.control_gain`` multiplies.
CONTROL_CHANNELS = SURFACE_CHANNELS

#: The name (``jax.ad_checkpoint.checkpoint_name``) of the surfaces' air velocities in the
#: surface frames, ``u`` ``(3, n, *L)``: the value that a rematerialised RK4 stage keeps
#: (:func:`flightjax._rollout.integrator.rk4_step_looped`), so that the reverse pass does
#: not recompute it inside the surface law's transposed kernels (docs/performance.md).
AIR_VELOCITY = "surface_air_velocity"
#: ... and of their six summed loads (force and moment about the CG), ``(6, *L)``.
LOADS = "surface_loads"

# Airfoil defaults (YASim's Wing::newSurface): 12 deg stall both ways in forward flow,
# 2 deg wide, peak 1.5; reverse-flow stalls "unmeasurable junk": 0.2267 rad (13 deg), sharp.
_AIRFOIL_STALL_ALPHA = (np.deg2rad(12.0), np.deg2rad(12.0), 0.2267, 0.2267)
_AIRFOIL_STALL_WIDTH = (np.deg2rad(2.0), np.deg2rad(2.0), 0.01, 0.01)
_AIRFOIL_STALL_PEAK = (1.5, 1.0)
_AIRFOIL_CZ = 10.0

#: YASim's surface terms and their neutral values (docs/model.md, section 3.8): at these
#: values the force law is the design note's (3.5).
YASIM_TERMS = {"cx": 1.0, "cy": 1.0, "shear": 0.0, "shear_tilt": 1.0, "induced": 0.0,
               "flap_lift": 0.0, "flap_drag": 1.0, "flap_effectiveness": 1.0,
               "slat_alpha": 0.0, "slat_drag": 1.0, "slat_always": 0.0,
               "spoiler_lift": 1.0, "spoiler_drag": 1.0, "moment_arm": 0.0,
               "transonic": 0.0, "mcrit": 0.6}


#: The static fields of :class:`Surface`: which terms the kernel evaluates.
STATIC_FIELDS = ("extended", "slipstream_term", "rate_term", "control_slipstream_term")


def _with_flags(surface, **flags):
    """`surface` with static fields set (`extended`, `slipstream_term`, `rate_term`: bools;
    `control_slipstream_term`: a tuple of stack indices; its leaves unchanged)."""
    leaves, treedef = jax.tree.flatten(surface)
    template = object.__new__(type(surface))
    for f in dataclasses.fields(surface):
        object.__setattr__(template, f.name, getattr(surface, f.name))
    for name, value in flags.items():
        value = (tuple(sorted({int(i) for i in value})) if name == "control_slipstream_term"
                 else bool(value))
        object.__setattr__(template, name, value)
    return jax.tree.unflatten(jax.tree.structure(template), leaves)


def with_control_slipstream_term(surface, indices):
    """`surface` (a stack, or a batch of stacks) with the control slipstream (docs/model.md,
    equation 3.16a) evaluated for the surfaces at `indices` of the stack (a sequence of
    ints; empty: for none), its leaves unchanged. For one unstacked surface, ``(0,)`` turns
    it on. Turning it on where the `control_slipstream` coefficients are 0 leaves the
    dynamics unchanged (to rounding) and lets a fit or a gradient move them from 0."""
    return _with_flags(surface, control_slipstream_term=indices)


def with_rate_term(surface, on: bool = True):
    """`surface` (one, a stack or a batch) with the rate factor evaluated (`on`) or not, its
    leaves unchanged (docs/model.md, section 3.12): at factors of 1 the dynamics are
    unchanged, and a fit or a gradient can move them."""
    return _with_flags(surface, rate_term=on)


def with_yasim_terms(surface, on: bool = True):
    """`surface` (one, a stack or a batch) with YASim's terms evaluated (`on`, the extended
    law of docs/model.md, equations 3.7-3.12) or not, its leaves unchanged: at the terms'
    neutral values the extended law is the note's (3.5) to rounding, and a fit or a
    gradient can move them (`induced`, `cx`). Off is only valid where every term is at its
    neutral value."""
    return _with_flags(surface, extended=on)


def with_slipstream_term(surface, on: bool = True):
    """`surface` (one, a stack or a batch) with the slipstream term evaluated (`on`) or
    not, its leaves unchanged (docs/model.md, section 3.10): turning it on for a surface
    whose `slipstream` coefficients are 0 leaves the dynamics unchanged and lets a fit or
    a gradient move them from 0."""
    return _with_flags(surface, slipstream_term=on)


def _axes_from_angles(i, d, s):
    """``R_s = Rx(-dihedral) Rz(sweep) R0 Ry_s(incidence)`` (:meth:`Surface.from_angles`)."""
    dt = i.dtype
    r0 = jnp.diag(jnp.array([1.0, -1.0, -1.0], dtype=dt))
    ex, ez = jnp.array([1.0, 0.0, 0.0], dtype=dt), jnp.array([0.0, 0.0, 1.0], dtype=dt)
    incid = axis_angle_matrix(jnp.array([0.0, 1.0, 0.0], dtype=dt), -i)  # about y_s
    rx = axis_angle_matrix(ex, -d)
    rz = axis_angle_matrix(ez, s)
    return rx @ rz @ r0 @ incid


def _arr(name, x, shape):
    # A tuple holding tracers (a constructor under vmap) is stacked first so that
    # as_array sees one traced array.
    if any(not val.is_concrete(leaf) for leaf in jax.tree.leaves(x)):
        x = jnp.asarray(x)
    return val.as_array(name, x, shape)


class Surface(eqx.Module):
    """One aerodynamic surface (or, with leading axes on every leaf, a stack or batch).
    (docs/model.md, section 3).

    Every field is an array leaf, so a surface can be differentiated, stacked
    (:meth:`stack`) and batched. Shapes below are for one surface; a stack of ``n``
    surfaces has a leading ``(n,)`` axis on every leaf (see :attr:`batch_shape`).

    **Fields:**

    - `position_b`: (3,) m, body FRD, relative to the aircraft reference point.
    - `axes_b`: (3, 3) rotation ``R_s`` (surface -> body); its columns are the surface's
      x (chord, towards the leading edge), y (span) and z ("up") axes in body coordinates.
    - `c0`: () m^2, force scale (carries the area).
    - `cz`: () z-force scale relative to x and y.
    - `cz0`: () z-force offset (lift at zero angle of attack).
    - `stall_alpha`: (4,) rad, stall angles of cases 0..3 (forward +, forward -,
      reverse +, reverse -); 0 means "no stall" (``f_s = 1``).
    - `stall_width`: (4,) rad, widths of the smoothed stalls.
    - `stall_peak`: (2,) pre-stall / post-stall-45-deg lift peak ratio, (forward, reverse).
    - `control_gain`: (4,) rad per unit input of (elevator, aileron, rudder, flaps). The
      deflection ``delta = control_gain @ inputs`` rotates the surface about its span axis,
      positive towards more lift (leading edge towards +z_s, like a flap going down).

    YASim's terms (docs/model.md, section 3.8), each neutral at its default, which keeps
    the design note's law (3.5):

    - `cx`, `cy`: () [1] scales of the chordwise and spanwise force.
    - `shear`: () rad [0] YASim's incidence (plus twist) as a shear of the flow,
      ``u_z -> u_z - shear u_x``, undone on the force after; `shear_tilt`: () [1] how:
      1 tilts the chordwise force (YASim >= 32), 0 the normal force (YASim's ORIGINAL).
    - `induced`: () [0] YASim's "induced drag" factor ``k`` (3.9).
    - `flap_lift`: () [0] flap lift increment per unit flap (YASim's flap lift - 1);
      `flap_drag`: () [1] flap drag factor; `flap_effectiveness`: () [1].
    - `slat_alpha`: () rad [0] stall-angle shift of a full slat; `slat_drag`: () [1];
      `slat_always`: () [0] 1: the full shift whatever the slat (YASim's ORIGINAL).
    - `spoiler_lift`: () [1] stall-factor scale of a full spoiler (any sign);
      `spoiler_drag`: () [1].
    - `moment_arm`: () m [0] lever of YASim's surface pitching moment (0.1667 chord).
    - `transonic`: () [0] 1: Prandtl-Glauert lift factor and wave drag; `mcrit`: () [0.6]
      critical Mach number.
    - `extended`: static bool: whether any of these is away from its neutral value (the
      kernel then evaluates them; otherwise it evaluates only the note's terms, which is
      the same law at the neutral values).

    flightjax's propeller slipstream (docs/model.md, section 3.10; not in YASim):

    - `slipstream`: () [0] the fraction of its propeller's far-wake velocity increase
      ``2 v_i`` that the surface's air gains along the propeller axis (equation 3.15);
      0 is YASim's model (no slipstream). The surface's propeller is the one whose axis
      line passes nearest to its position (ties share equally; equation 3.16).
    - `slipstream_term`: static bool: whether the kernel evaluates the slipstream (True
      when `slipstream` is given, even as 0, so that a fit can move it from 0; otherwise
      the term costs nothing).
    - `control_slipstream`: () [0], >= 0: the further fraction of the far-wake increase
      that the force *of the control deflection alone* gains, beyond `slipstream`
      (equation 3.16a): the deflection's increment in force is evaluated in the flow
      washed by ``slipstream + control_slipstream``, the rest of the surface's force in
      the flow washed by `slipstream`. JSBSim's c172p washes its elevator's and rudder's
      deflections this way and not their surfaces.
    - `control_slipstream_term`: static tuple of ints: the indices in the stack of the
      surfaces for which the kernel evaluates it (``(0,)`` for one surface given
      `control_slipstream`, even as 0; empty: the term costs nothing). Each costs two more
      evaluations of the force law (:func:`with_control_slipstream_term`).

    flightjax's rate factor (docs/model.md, section 3.12; not in YASim):

    - `rate_factor`: () [1] scale of the air velocity the surface's rotation about the CG
      induces, ``-k omega x (p_s - c)`` in (3.1) (equation 3.18): 1 is YASim's model; above
      1 on a tail stands for the lag of the wing's downwash (the angle-of-attack-rate
      damping), below 1 on a wing for the lower lift slope of a rolling wing's
      antisymmetric loading. The torque's lever arm is not scaled.
    - `rate_term`: static bool: whether the kernel evaluates it (True when `rate_factor` is
      given, even as 1).

    Which control drives a surface's flap, slat, spoiler or incidence is the aircraft's
    :class:`~flightjax._physics.control_map.ControlMap` (docs/model.md, section 3.9).
    """

    position_b: jax.Array
    axes_b: jax.Array
    c0: jax.Array
    cz: jax.Array
    cz0: jax.Array
    stall_alpha: jax.Array
    stall_width: jax.Array
    stall_peak: jax.Array
    control_gain: jax.Array
    cx: jax.Array
    cy: jax.Array
    shear: jax.Array
    shear_tilt: jax.Array
    induced: jax.Array
    flap_lift: jax.Array
    flap_drag: jax.Array
    flap_effectiveness: jax.Array
    slat_alpha: jax.Array
    slat_drag: jax.Array
    slat_always: jax.Array
    spoiler_lift: jax.Array
    spoiler_drag: jax.Array
    moment_arm: jax.Array
    transonic: jax.Array
    mcrit: jax.Array
    slipstream: jax.Array
    control_slipstream: jax.Array
    rate_factor: jax.Array
    extended: bool = eqx.field(static=True, default=False)
    slipstream_term: bool = eqx.field(static=True, default=False)
    rate_term: bool = eqx.field(static=True, default=False)
    control_slipstream_term: tuple = eqx.field(static=True, default=())

    def __init__(
        self,
        position_b,
        axes_b,
        *,
        c0,
        cz=None,
        cz0=0.0,
        stall_alpha=None,
        stall_width=None,
        stall_peak=None,
        control_gain=(0.0, 0.0, 0.0, 0.0),
        airfoil: bool = False,
        name: str = "surface",
        extended: bool | None = None,
        slipstream=None,
        slipstream_term: bool | None = None,
        control_slipstream=None,
        control_slipstream_term: bool | None = None,
        rate_factor=None,
        rate_term: bool | None = None,
        **yasim_terms,
    ):
        """Validate and convert concrete inputs; see the class docstring for the fields.

        **Arguments:** the fields, plus:

        - `airfoil`: choose the defaults of `cz`, `stall_*` for an airfoil (True: ``cz =
          10``, stalls ``(12, 12, 13, 13)`` deg, widths ``(2, 2, 0.57, 0.57)`` deg, peaks
          ``(1.5, 1)``, as YASim's wings) or a non-airfoil (False: ``cz = 1``, no stall,
          peaks ``(1, 1)``). Explicit arguments always win.
        - `name`: used only in error messages (``wing_left.c0: must be >= 0, got -1.0``).
        - `extended`: None: True if any of YASim's terms is given away from its neutral
          value (they must be concrete then); else as given (traced constructors).
        - `slipstream`: the slipstream coefficient (docs/model.md, section 3.10), >= 0;
          None: 0 without the term.
        - `slipstream_term`: None: True if `slipstream` is given (0 included); else as
          given.
        - `control_slipstream`: the control slipstream coefficient (docs/model.md,
          equation 3.16a), >= 0; None: 0 without the term. `control_slipstream_term`:
          None: on if `control_slipstream` is given (0 included); else as given.
        - `rate_factor`: the rate factor (docs/model.md, section 3.12), >= 0; None: 1
          without the term. `rate_term`: None: True if `rate_factor` is given; else as
          given.
        - `**yasim_terms`: YASim's terms (``cx``, ``shear``, ``flap_lift``, ...: see the
          class docstring); an unknown name is an error.

        Raises `InputError` for negative `c0`, `cz` or stall angles, a zero stall width
        where the stall angle is nonzero, a peak <= 0 where a stall angle uses it,
        non-finite values, or an `axes_b` that is not a proper rotation. Checks are
        skipped for traced values.
        """
        if cz is None:
            cz = _AIRFOIL_CZ if airfoil else 1.0
        if stall_alpha is None:
            stall_alpha = _AIRFOIL_STALL_ALPHA if airfoil else (0.0, 0.0, 0.0, 0.0)
        if stall_width is None:
            stall_width = _AIRFOIL_STALL_WIDTH if airfoil else (0.0, 0.0, 0.0, 0.0)
        if stall_peak is None:
            stall_peak = _AIRFOIL_STALL_PEAK if airfoil else (1.0, 1.0)
        self.position_b = _arr(f"{name}.position_b", position_b, (3,))
        self.axes_b = _arr(f"{name}.axes_b", axes_b, (3, 3))
        self.c0 = _arr(f"{name}.c0", c0, ())
        self.cz = _arr(f"{name}.cz", cz, ())
        self.cz0 = _arr(f"{name}.cz0", cz0, ())
        self.stall_alpha = _arr(f"{name}.stall_alpha", stall_alpha, (4,))
        self.stall_width = _arr(f"{name}.stall_width", stall_width, (4,))
        self.stall_peak = _arr(f"{name}.stall_peak", stall_peak, (2,))
        self.control_gain = _arr(f"{name}.control_gain", control_gain, (4,))
        unknown = sorted(set(yasim_terms) - set(YASIM_TERMS))
        if unknown:
            raise val.InputError(f"{name}: unknown surface coefficient(s) {unknown}; the "
                                 f"known ones are {sorted(YASIM_TERMS)}")
        neutral = True
        for field, default in YASIM_TERMS.items():
            value = _arr(f"{name}.{field}", yasim_terms.get(field, default), ())
            setattr(self, field, value)
            if field in yasim_terms:
                if not val.is_concrete(value):
                    neutral = False if extended is None else neutral
                elif np.any(np.asarray(value) != default):
                    neutral = False
        self.extended = (not neutral) if extended is None else bool(extended)
        self.slipstream = _arr(f"{name}.slipstream", 0.0 if slipstream is None else slipstream,
                               ())
        self.slipstream_term = (slipstream is not None if slipstream_term is None
                                else bool(slipstream_term))
        val.require_nonnegative(f"{name}.slipstream", self.slipstream)
        self.control_slipstream = _arr(f"{name}.control_slipstream",
                                       0.0 if control_slipstream is None
                                       else control_slipstream, ())
        on = (control_slipstream is not None if control_slipstream_term is None
              else bool(control_slipstream_term))
        self.control_slipstream_term = (0,) if on else ()
        val.require_nonnegative(f"{name}.control_slipstream", self.control_slipstream)
        self.rate_factor = _arr(f"{name}.rate_factor",
                                1.0 if rate_factor is None else rate_factor, ())
        self.rate_term = rate_factor is not None if rate_term is None else bool(rate_term)
        val.require_nonnegative(f"{name}.rate_factor", self.rate_factor)
        val.require_orthonormal(f"{name}.axes_b", self.axes_b)
        val.require_nonnegative(f"{name}.c0", self.c0)
        val.require_nonnegative(f"{name}.cz", self.cz)
        val.require_nonnegative(f"{name}.stall_alpha", self.stall_alpha)
        val.require_nonnegative(f"{name}.stall_width", self.stall_width)
        val.require_nonnegative(f"{name}.stall_peak", self.stall_peak)
        if val.is_concrete(self.stall_alpha) and val.is_concrete(self.stall_peak):
            a, p = np.asarray(self.stall_alpha), np.asarray(self.stall_peak)
            used = np.stack([(a[..., 0] != 0) | (a[..., 1] != 0),
                             (a[..., 2] != 0) | (a[..., 3] != 0)], axis=-1)
            bad = used & ~(p > 0)
            if bad.any():
                i = int(np.argmax(bad.reshape(-1)) % 2)
                raise val.InputError(
                    f"{name}.stall_peak[{i}]: must be > 0 where a stall angle uses it "
                    f"(the {'forward' if i == 0 else 'reverse'} flow cases), got "
                    f"{float(p.reshape(-1, 2)[np.argmax(bad.reshape(-1, 2).any(-1))][i])!r}")
        # spoiler_lift may be negative (a spoiler that reverses the lift: YASim reads any
        # number; ASK-21's airbrakes have lift="-4.3")
        for field in ("cx", "cy", "flap_drag", "flap_effectiveness", "slat_drag",
                      "spoiler_drag", "moment_arm", "mcrit"):
            val.require_nonnegative(f"{name}.{field}", getattr(self, field))
        for field in ("shear_tilt", "slat_always", "transonic"):
            val.require_range(f"{name}.{field}", getattr(self, field), 0.0, 1.0)
        if val.is_concrete(self.stall_alpha) and val.is_concrete(self.stall_width):
            a, w = np.asarray(self.stall_alpha), np.asarray(self.stall_width)
            bad = (a != 0) & ~(w > 0)
            if bad.any():
                i = int(np.argmax(bad))
                raise val.InputError(
                    f"{name}.stall_width[{i}]: must be > 0 where the stall angle is nonzero "
                    f"(stall width 0 with stall_alpha[{i}] = {a[i].item()!r}), "
                    f"got {w[i].item()!r}"
                )

    @classmethod
    def from_axes(cls, position_b, x_axis_b, z_axis_b, *, name: str = "surface", **coefficients):
        """A surface from its chord (x) and "up" (z) axes in body coordinates.

        **Arguments:**

        - `position_b`: (3,) m, body frame.
        - `x_axis_b`: (3,) unit chord axis (towards the leading edge).
        - `z_axis_b`: (3,) unit "up" axis, perpendicular to `x_axis_b`; lift at positive
          angle of attack points along it. A vertical fin has ``z_axis_b = (0, -1, 0)``
          (side force to the left for wind from the right).
        - `name`, `**coefficients`: as :class:`Surface` (``c0`` is required).

        The span axis is ``y = z x x``. (The force does not depend on the sign of the span
        axis.) Raises `InputError` unless the two axes are orthonormal to 1e-6.
        """
        x = _arr(f"{name}.x_axis_b", x_axis_b, (3,))
        z = _arr(f"{name}.z_axis_b", z_axis_b, (3,))
        if val.is_concrete(x) and val.is_concrete(z):
            for label, v in (("x_axis_b", x), ("z_axis_b", z)):
                n = float(np.linalg.norm(np.asarray(v)))
                if abs(n - 1.0) > 1e-6:
                    raise val.InputError(
                        f"{name}.{label}: must be a unit vector, got |{label}| = {n:.6g}"
                    )
            dot = float(np.asarray(x) @ np.asarray(z))
            if abs(dot) > 1e-6:
                raise val.InputError(
                    f"{name}.z_axis_b: must be perpendicular to x_axis_b (orthonormal axes), "
                    f"got x_axis_b . z_axis_b = {dot:.6g}"
                )
        axes_b = jnp.stack([x, jnp.cross(z, x), z], axis=1)
        return cls(position_b, axes_b, name=name, **coefficients)

    @classmethod
    def from_angles(
        cls, position_b, *, incidence=0.0, dihedral=0.0, sweep=0.0, name: str = "surface",
        **coefficients,
    ):
        """A surface from incidence, dihedral and sweep angles (rad), for a RIGHT-side surface.

        At zero angles the surface lies flat: chord ``x_s = +x_b``, up ``z_s = -z_b``, span
        ``y_s = z_s x x_s = -y_b``. Then, in this order (YASim's wing frame):

        - `incidence`: rotation about the span axis, positive = leading edge up (the same
          rotation as a positive control deflection);
        - `sweep`: rotation about body z, positive = tip at +y_b moved aft; the chord turns
          with it and stays perpendicular to the swept span;
        - `dihedral`: rotation about body x, positive = tip at +y_b raised. ``pi/2`` stands
          the surface up as a vertical fin with ``z_s = -y_b`` (force to the left, i.e. a
          stabilising side force, for wind from the right); `sweep` then sweeps the fin aft.

        ``R_s = Rx(-dihedral) @ Rz(sweep) @ R0 @ Ry_s(incidence)``: the tip direction is
        ``(-sin L, cos L cos G, -cos L sin G)`` (L sweep, G dihedral), so the dihedral
        is exact in front view and the sweep in the surface's own plane; the chord lies in
        the plane of body x and the span. For the left-side twin use :meth:`mirror`. Angles
        may be traced (the constructor works under ``vmap``).

        **Arguments:** `position_b` (3,) m; the angles; `name`, `**coefficients` as
        :class:`Surface`.
        """
        i = _arr(f"{name}.incidence", incidence, ())
        d = _arr(f"{name}.dihedral", dihedral, ())
        s = _arr(f"{name}.sweep", sweep, ())
        return cls(position_b, val.concrete_jit(_axes_from_angles, i, d, s), name=name,
                   **coefficients)

    @staticmethod
    def stack(surfaces: Sequence[Surface]) -> Surface:
        """Stack surfaces into one `Surface` whose leaves have a leading ``(n,)`` axis."""
        surfaces = list(surfaces)
        if not surfaces or not all(isinstance(s, Surface) for s in surfaces):
            raise val.InputError("Surface.stack: expected a non-empty sequence of Surface")
        shapes = {s.batch_shape for s in surfaces}
        if len(shapes) != 1:
            raise val.InputError(f"Surface.stack: surfaces have different batch shapes {shapes}")
        flags = {f: any(getattr(s, f) for s in surfaces)
                 for f in STATIC_FIELDS if f != "control_slipstream_term"}
        # the control slipstream is evaluated for the surfaces that have it, by index
        flags["control_slipstream_term"] = tuple(
            i for i, s in enumerate(surfaces) if s.control_slipstream_term)
        surfaces = [s if all(getattr(s, f) == v for f, v in flags.items())
                    else _with_flags(s, **flags) for s in surfaces]
        return jax.tree.map(lambda *xs: jnp.stack(xs), *surfaces)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading axes shared by all leaves: ``()`` for one surface, ``(n,)`` for a stack."""
        return tuple(self.c0.shape)

    def mirror(self, *, flip_aileron: bool = True) -> Surface:
        """The mirror image across the body x-z plane (the left-side twin of a right wing).

        Position ``y -> -y``; chord and up axes reflected, span axis recomputed so the frame
        stays right-handed. Symmetric controls (elevator, flaps) deflect both twins alike;
        with `flip_aileron` the aileron gain changes sign (ailerons act antisymmetrically).
        Works on single and stacked surfaces.
        """
        m = jnp.array([1.0, -1.0, 1.0], dtype=self.axes_b.dtype)
        axes = m[:, None] * self.axes_b * jnp.array([1.0, -1.0, 1.0], dtype=self.axes_b.dtype)
        flip = jnp.array([1.0, -1.0 if flip_aileron else 1.0, 1.0, 1.0], self.control_gain.dtype)
        return eqx.tree_at(
            lambda s: (s.position_b, s.axes_b, s.control_gain),
            self,
            (self.position_b * m, axes, self.control_gain * flip),
        )


# --------------------------------------------------------------------------- the kernel


class SurfaceCoefficients(NamedTuple):
    """Surface coefficients in the kernel layout, per element ``(*E, *L')`` (``E``: ``()``
    for one surface, ``(n,)`` for a stack; ``L'``: the lane shape, or size-1 lanes for
    coefficients shared by a batch). Made by :func:`prepare_surfaces`.
    (docs/model.md, table 3.1, section 9)

    - `r_b`: ``(3, *E, *L')`` m, position relative to the CG.
    - `axes`: ``(3, 3, *E, *L')``, ``axes[j][i]``: component ``i`` (body) of axis ``j``
      (chord, span, up) before deflection.
    - `gain`: ``(4, *E, *L')`` rad per unit of (elevator, aileron, rudder, flaps).
    - `half_c0`: m^2, ``c0 / 2``; `cz`, `cz0`.
    - `inv_w`: ``(4, *E, *L')`` 1/rad, per flow case: 1 / stall width (0: no stall).
    - `t0`: ``(4, *E, *L')``, stall angle / stall width (0: no stall).
    - `boost`: ``(4, *E, *L')``, the pre-stall factor ``c_s / (2 a_p)`` (1: no stall).
    - `yasim`: None (every surface at the note's law), or a dict of YASim's terms
      (:data:`YASIM_TERMS`), each ``(*E, *L')``, plus ``"alpha0"``, ``"width0"``, the
      unshifted forward stall angle and width (the flap fade's), and ``"inv_w0"``.
    - `rate`: None (no rate term), or ``(*E, *L')`` each surface's rate factor (3.18).
    - `wash`: None (no slipstream term), or ``(weights, direction)``: ``weights``
      ``(n_p, *E, *L')`` the share of propeller ``p``'s far-wake increase each surface
      gains (its `slipstream` coefficient on its nearest propeller, equation 3.16) and
      ``direction`` ``(3, n_p, *L')`` the body direction it gains it in (``-axis``,
      equation 3.15).
    - `increments`: None (no control slipstream), or the :class:`ControlIncrements` that
      say which elements after the aircraft's ``n`` surfaces are the control increments of
      equation 3.16a (the stack then has ``n + 2 m`` elements).
    """

    r_b: jax.Array
    axes: jax.Array
    gain: jax.Array
    half_c0: jax.Array
    cz: jax.Array
    cz0: jax.Array
    inv_w: jax.Array
    t0: jax.Array
    boost: jax.Array
    yasim: dict | None = None
    wash: tuple | None = None
    rate: jax.Array | None = None
    increments: ControlIncrements | None = None


@jax.tree_util.register_static
@dataclasses.dataclass(frozen=True)
class ControlIncrements:
    """Where the control slipstream's elements are in a prepared stack (docs/model.md,
    equation 3.16a; static, no array leaves): the aircraft's `n` surfaces come first (those
    at `indices` undeflected: the surface at rest in its own slipstream), then ``m =
    len(indices)`` copies of those surfaces deflected, in the flow washed by ``slipstream +
    control_slipstream``, then ``m`` copies undeflected in the same flow with their force
    negated: the last two blocks sum to the deflection's increment in the washed flow."""

    n: int
    indices: tuple

    def at_rest(self) -> np.ndarray:
        """``(n,)`` bool: the base surfaces evaluated undeflected."""
        rest = np.zeros(self.n, dtype=bool)
        rest[list(self.indices)] = True
        return rest


def _with_increments(surfaces: Surface, batched: bool):
    """`surfaces` extended by the control slipstream's two blocks (:class:`ControlIncrements`,
    docs/model.md, equation 3.16a), and the increments. One gather per leaf; the blocks
    differ from their surfaces in three leaves: the gains (0 for an undeflected element),
    `c0` (negated in the last block) and `slipstream` (``slipstream + control_slipstream``
    in the two blocks; the base's is 0 without the slipstream term)."""
    ax = 1 if batched else 0
    n = surfaces.c0.shape[ax]
    idx = tuple(int(i) for i in surfaces.control_slipstream_term)
    if any(not 0 <= i < n for i in idx):
        raise val.InputError(f"surfaces.control_slipstream_term: indices {idx} outside the "
                             f"stack of {n} surfaces")
    inc = ControlIncrements(n, idx)
    m = len(idx)
    gather = np.concatenate([np.arange(n), idx, idx]).astype(np.int32)
    ext = jax.tree.map(lambda x: jnp.take(x, gather, axis=ax), surfaces)
    block = np.repeat([0, 1, 2], [n, m, m])
    deflected = np.concatenate([~inc.at_rest(), np.ones(m, bool), np.zeros(m, bool)])
    sign = np.where(block == 2, -1.0, 1.0)
    washed = (block > 0).astype(float)
    base = ext.slipstream if surfaces.slipstream_term else jnp.zeros_like(ext.slipstream)
    dt = ext.c0.dtype
    return eqx.tree_at(
        lambda s: (s.control_gain, s.c0, s.slipstream), ext,
        (ext.control_gain * jnp.asarray(deflected[:, None], dt),
         ext.c0 * jnp.asarray(sign, dt),
         base + jnp.asarray(washed, dt) * ext.control_slipstream)), inc


def expand_actuators(act: SurfaceActuators, rest: SurfaceActuators,
                     inc: ControlIncrements) -> SurfaceActuators:
    """The moving parts of the ``n + 2 m`` elements of a stack with control increments
    (:class:`ControlIncrements`): each part ``(n, *L)`` of `act` (this step's) and `rest`
    (every control at 0) becomes ``(n + 2 m, *L)``: the base surfaces (at rest where they
    have the term), the deflected block, the block at rest (docs/model.md, equation
    3.16a)."""
    idx = np.asarray(inc.indices, dtype=np.int32)
    keep_rest = inc.at_rest()

    def one(a, r):
        mask = keep_rest.reshape((-1,) + (1,) * (a.ndim - 1))
        return jnp.concatenate([jnp.where(mask, r, a), a[idx], r[idx]])

    return SurfaceActuators(*(one(a, r) for a, r in zip(act, rest, strict=True)))


class SurfaceFrames(NamedTuple):
    """Deflected surface frames of one step (:func:`surface_frames`): for each surface
    axis ``j`` (chord, span, up) its body components `e` ``(3, 3, *E, *L)`` (``e[j][i]``)
    and its moment arm ``m_j = r x e_j`` `m` ``(3, 3, *E, *L)``. The surface air velocity
    is then ``u_j = e_j . v_air - k m_j . omega`` (``k`` the rate factor, 1 without the
    term, equation 3.18) and the loads ``F_b = sum_j e_j F_j``, ``tau_b = sum_j m_j F_j``
    (docs/model.md, equations 3.1 and 3.6)."""

    e: jax.Array
    m: jax.Array


def slipstream_shares(surfaces: Surface, propellers) -> jax.Array:
    """``(*B, n, n_p)``: the share of each propeller's slipstream that reaches each surface,
    before its `slipstream` coefficient (docs/model.md, equation 3.16): 1 for the
    propeller whose axis line (through its hub along its axis) passes nearest to the
    surface's position, shared equally among propellers within 1 mm of the nearest; 0
    for the others. Piecewise constant in the positions: no gradient flows through it.

    `surfaces`, `propellers`: stacks with the same leading batch axes (``(*B, n, ...)``,
    ``(*B, n_p, ...)``)."""
    ps = jax.lax.stop_gradient(surfaces.position_b)[..., :, None, :]
    hub = jax.lax.stop_gradient(propellers.position_b)[..., None, :, :]
    axis = jax.lax.stop_gradient(propellers.axis_b)[..., None, :, :]
    r = ps - hub
    perp = r - jnp.sum(r * axis, axis=-1, keepdims=True) * axis
    d2 = jnp.sum(perp * perp, axis=-1)
    d = jnp.sqrt(d2)
    near = d <= jnp.min(d, axis=-1, keepdims=True) + 1e-3
    share = near.astype(d.dtype)
    return share / jnp.sum(share, axis=-1, keepdims=True)


def prepare_surfaces(surfaces: Surface, cg_b, n_lanes: int = 0, batched: bool = False,
                     propellers=None) -> SurfaceCoefficients:
    """:class:`SurfaceCoefficients` of one surface, a stack, or a batch of stacks.

    **Arguments:**

    - `surfaces`: a :class:`Surface` whose leaves are ``(*B, *E, ...)`` (``B`` one batch
      axis if `batched`).
    - `cg_b`: ``(3, *L')`` m, the CG in the kernel layout (or ``(3,)``).
    - `n_lanes`, `batched`: the layout (:func:`flightjax._physics.layout.to_kernel`).
    - `propellers`: the aircraft's stacked :class:`~flightjax.Propeller` (leaves
      ``(*B, n_p, ...)``) or None; with the static ``surfaces.slipstream_term`` the
      slipstream's weights and directions (docs/model.md, section 3.10); with
      ``surfaces.control_slipstream_term`` the stack is extended by the control
      increments' elements (:class:`ControlIncrements`, equation 3.16a).

    The four flow cases (docs/model.md, equation 3.3) get their stall constants here:
    the stall angle, width and peak of each case and the positive stall angle of its flow
    direction, so that the kernel only selects among four precomputed values.
    """
    def k(x, n_comp=0, reverse=False):
        return to_kernel(x, n_comp, n_lanes, batched, reverse=reverse)

    increments = None
    if surfaces.control_slipstream_term and propellers is not None:  # (3.16a)
        surfaces, increments = _with_increments(surfaces, batched)
    n_elem = surfaces.c0.ndim - (1 if batched else 0)
    cg = jnp.asarray(cg_b)
    cg = cg.reshape(cg.shape[:1] + (1,) * n_elem + cg.shape[1:])
    sa = k(surfaces.stall_alpha, 1)
    sw = k(surfaces.stall_width, 1)
    sp = k(surfaces.stall_peak, 1)
    c_s = jnp.stack([sp[0], sp[0], sp[1], sp[1]])
    a_pos = jnp.stack([sa[0], sa[0], sa[2], sa[2]])
    a_p = where(a_pos > 0, a_pos, sa)
    a_p_safe = where(a_p > 0, a_p, 1.0)
    w_safe = where(sw > 0, sw, 1.0)
    stall = sa > 0  # a case without a stall angle has f_s = 1: boost 1, t = 0
    inv_w = where(stall, 1.0 / w_safe, 0.0)
    yasim = None
    if surfaces.extended:
        yasim = {f: k(getattr(surfaces, f)) for f in YASIM_TERMS}
        yasim["alpha0"], yasim["width0"] = sa[0], sw[0]
        yasim["inv_w0"] = inv_w[0]
    wash = None
    if (surfaces.slipstream_term or increments is not None) and propellers is not None:
        weights = surfaces.slipstream[..., None] * slipstream_shares(surfaces, propellers)
        weights = k(weights)  # (n, n_p, *L') -> (n_p, n, *L')
        wash = (jnp.swapaxes(weights, 0, 1),
                -to_kernel(propellers.axis_b, 1, n_lanes, batched))
    return SurfaceCoefficients(
        r_b=k(surfaces.position_b, 1) - cg, axes=k(surfaces.axes_b, 2, reverse=True),
        gain=k(surfaces.control_gain, 1), half_c0=0.5 * k(surfaces.c0), cz=k(surfaces.cz),
        cz0=k(surfaces.cz0), inv_w=inv_w, t0=sa * inv_w,
        boost=where(stall, c_s / (2 * a_p_safe), 1.0), yasim=yasim, wash=wash,
        rate=k(surfaces.rate_factor) if surfaces.rate_term else None,
        increments=increments)


def surface_frames(s: SurfaceCoefficients, inputs=None) -> SurfaceFrames:
    """The deflected frames of one step (docs/model.md, equation 3.2).

    `inputs`: ``(4, *L)`` or ``(4,)`` (elevator, aileron, rudder, flaps), or None (no
    deflection). The deflection ``delta = gain . inputs`` turns the chord and up axes about
    the span: ``x' = cos(delta) x + sin(delta) z``, ``z' = cos(delta) z - sin(delta) x``.
    """
    x, y, z = s.axes[0], s.axes[1], s.axes[2]
    if inputs is None:
        e = (x, y, z)
    else:
        u = jnp.asarray(inputs)
        u = u.reshape(u.shape[:1] + (1,) * (s.gain.ndim - u.ndim) + u.shape[1:])
        delta = s.gain[0] * u[0] + s.gain[1] * u[1] + s.gain[2] * u[2] + s.gain[3] * u[3]
        c, sn = jnp.cos(delta), jnp.sin(delta)
        c, sn = c[None], sn[None]
        e = (c * x + sn * z, jnp.broadcast_to(y, jnp.broadcast_shapes(y.shape, c.shape)),
             c * z - sn * x)
    m = tuple(jnp.stack(cross(s.r_b, ej)) for ej in e)
    return SurfaceFrames(jnp.stack(e), jnp.stack(m))


def _flow_case(ux, uz, a):
    """The value of the flow case of (ux, uz) among ``a[0..3]`` (docs/model.md, table
    3.1): forward (``u_x < 0``) or reverse, positive (``u_z >= 0``) or negative."""
    forward = ux < 0
    positive = uz >= 0
    return where(forward, where(positive, a[0], a[1]), where(positive, a[2], a[3]))


def stall_factor_s(s: SurfaceCoefficients, ux, uz, slat_shift=None):
    """The stall factor ``f_s`` (docs/model.md, equation 3.4) of air velocity components
    ``u_x``, ``u_z`` in the surface frame (any positive multiple of the flow direction:
    only ``alpha = |u_z / u_x|`` and the signs count), elementwise.

    The four branches of the equation are folded into the smoothstep, which equals them
    exactly at its ends (``t <= 0``: ``phi = 0``, ``f = boost``; ``t >= 1``: ``f = 1``) and
    has zero slope there; no stall: boost 1 and ``t = 0``; edgewise flow
    (``|u_x| <= tiny**(1/4)``, 1e-77 in float64): ``t = 1``, ``f = 1``. Branch-free with
    finite gradients everywhere. `slat_shift` (rad, or None): YASim's slat moves the
    stall angle of case 0 (forward, positive) by it (docs/model.md, equation 3.10).
    """
    inv_w, t0, boost = (_flow_case(ux, uz, a) for a in (s.inv_w, s.t0, s.boost))
    if slat_shift is not None:  # t0 = a_s / w_s of case 0 moves by shift / w_s
        case0 = (ux < 0) & (uz >= 0)
        t0 = t0 + where(case0, slat_shift * inv_w, 0.0)
    dtype = jnp.result_type(ux, inv_w)
    abs_ux = jnp.abs(ux)
    edgewise = abs_ux <= jnp.finfo(dtype).tiny ** 0.25
    alpha = jnp.abs(uz) / where(edgewise, 1.0, abs_ux)
    t = jnp.clip(where(edgewise, 1.0, alpha * inv_w - t0), 0.0, 1.0)
    phi = t * t * (3 - 2 * t)
    return boost * (1 - phi) + phi


class SurfaceActuators(NamedTuple):
    """The positions of YASim's moving parts on each surface, one step
    (:func:`flightjax._physics.control_map.surface_actuators`), each ``(n, *L)``: `flap`
    in [-1, 1], `slat` and `spoiler` in [0, 1], `incidence` rad (added to the shear).
    (docs/model.md, section 3.8)"""

    flap: jax.Array
    slat: jax.Array
    spoiler: jax.Array
    incidence: jax.Array


def _smoothstep(t):
    return t * t * (3 - 2 * t)


def surface_force_s(s: SurfaceCoefficients, u, rho, act: SurfaceActuators | None = None,
                    speed_of_sound=None):
    """The force law in the surface frame: ``(F_s, M_s)``, ``F_s`` ``(3, *E, *L)`` N and
    ``M_s`` ``(*E, *L)`` N m (the surface's own pitching moment about its span axis, or
    None), from the air velocity ``u`` (3 components, surface frame, m/s) and density
    `rho` (kg/m^3, broadcastable).

    The note's law (docs/model.md, equation 3.5),
    ``F_s = (rho/2) c0 (|u| u_x, |u| u_y, cz f_s |u| u_z + cz0 |u|^2)``, written so that
    value and gradients are finite (and zero) at zero wind (``|u|`` below ``tiny**(1/4)``
    counts as zero). For surfaces with YASim's terms (``s.yasim``), the extended law
    (docs/model.md, equations 3.7-3.12): the shear, the slat's stall shift, the spoiler,
    the flap's lift (faded past the stall) and drag, the chordwise and spanwise scales,
    the "induced drag" term, the undoing of the shear, the transonic corrections (Mach
    number from `speed_of_sound`, m/s) and the pitching moment; `act` gives the moving
    parts' positions (None: all 0).
    """
    ux, uy, uz = u[0], u[1], u[2]
    n2 = ux * ux + uy * uy + uz * uz
    moving = n2 > jnp.finfo(n2.dtype).tiny ** 0.5
    n = where(moving, jnp.sqrt(where(moving, n2, 1.0)), 0.0)
    y = s.yasim
    if y is None:  # the note's law (3.5): every term of (3.7)-(3.12) at its neutral value
        f = stall_factor_s(s, ux, uz)
        qn = s.half_c0 * rho * n
        return jnp.stack([qn * ux, qn * uy, qn * (s.cz * f * uz + s.cz0 * n)]), None
    # the unit flow direction (zero at zero wind); every term below is O(1) in it
    inv_n = where(moving, 1.0 / where(moving, n, 1.0), 0.0)
    ex, ey, ez = ux * inv_n, uy * inv_n, uz * inv_n
    zero = jnp.zeros_like(ex)
    flap, slat, spoiler, incidence = (
        (zero, zero, zero, zero) if act is None else act)
    shear = y["shear"] + incidence
    ez_s = ez - shear * ex                                            # (3.7)
    slat_shift = y["slat_alpha"] * (y["slat_always"] + (1 - y["slat_always"]) * slat)
    f = stall_factor_s(s, ex, ez_s, slat_shift)                       # (3.4), (3.10)
    f = f * (1 + spoiler * (y["spoiler_lift"] - 1))
    excess = (f - 1) * s.cz * ez_s            # the pre-stall lift beyond the plain normal force
    # flap lift (3.8), faded out with |u_z| through the unshifted forward stall
    has_stall = y["alpha0"] > 0
    fade_t = jnp.clip((jnp.abs(ez_s) - y["alpha0"]) * y["inv_w0"], 0.0, 1.0)
    fade = where(has_stall, 1.0 - _smoothstep(fade_t), 0.0)
    flap_lift = s.cz * flap * y["flap_lift"] * y["flap_effectiveness"] * fade
    Z = s.cz * ez_s + s.cz0 + excess + flap_lift
    X = ex
    tr = y["transonic"] > 0
    if speed_of_sound is not None:  # (3.12): Prandtl-Glauert factor, wave drag
        mach = n / speed_of_sound
        m_lo = where(mach < 0.8, mach, 0.0)
        m_hi = where(mach >= 1.2, mach, 2.0)
        pg = where(mach < 0.8, 1.0 / jnp.sqrt(1.0 - m_lo * m_lo),
                   where(mach < 1.2, -1.7671 + mach * (0.4495 + mach * (
                       10.3423 - 6.9237 * mach)), 2.0 / ((m_hi * m_hi - 1.0) * jnp.pi)))
        Z = where(tr, Z * pg, Z)
        over = jnp.maximum(jnp.minimum(mach, 1.0) - y["mcrit"], 0.0)
        wave = where(tr & (mach > y["mcrit"]), 9.5 * over ** 2.8 + 0.00193, 0.0)
        X = X + wave
    # control drag (3.9): flaps, spoilers, slats
    D = y["cx"] * X
    cz_safe = where(s.cz > 0, s.cz, 1.0)
    cz0_y = where(s.cz > 0, s.cz0 / cz_safe, 0.0)      # YASim's camber lift per unit cz
    fl = y["flap_lift"]
    fl_safe = where(fl != 0, fl, 1.0)
    up = where(fl != 0, jnp.maximum(-flap - cz0_y / fl_safe, 0.0), 0.0)
    q_f = where(flap >= 0, flap, up)
    d_flap = jnp.abs(Z * (fl - cz0_y) * y["alpha0"] * q_f)
    D = (D + where(D >= 0, d_flap, -d_flap)) * (1 + q_f * (y["flap_drag"] - 1)) \
        * (1 + spoiler * (y["spoiler_drag"] - 1)) * (1 + slat * (y["slat_drag"] - 1))
    Y = y["cy"] * ey
    # YASim's "induced drag" term, along the sheared flow direction (3.9)
    k = y["induced"] * Z * ez_s
    X, Y, Z2 = D - k * ex, Y - k * ey, Z - k * ez_s
    # undo the shear (3.11): tilt the chordwise (>= v32) or the normal force (ORIGINAL)
    tilt = y["shear_tilt"]
    X, Z2 = X - tilt * shear * Z2, Z2 + (1 - tilt) * shear * X
    q = s.half_c0 * rho * n2
    moment = q * y["moment_arm"] * (flap_lift - (s.cz0 + excess))      # (3.12)
    return jnp.stack([q * X, q * Y, q * Z2]), moment


def _shared(x, n_elem_axes):
    """Whether `x`'s lane axes (after its `n_elem_axes` leading axes) are all size 1."""
    return all(d == 1 for d in x.shape[n_elem_axes:])


def _surface_matrix(fr: SurfaceFrames):
    """The frames as one ``(3, 6, n)`` matrix ``K``: ``u = K (v_air, -omega)``,
    ``(F_b, tau_b) = K^T F``, when they are shared by the lanes; else None."""
    e, m = fr.e, fr.m
    if e.ndim == 3 or _shared(e, 3):
        return jnp.concatenate([e.reshape(e.shape[:3]), m.reshape(m.shape[:3])], axis=1)
    return None


def _wash_matrix(fr: SurfaceFrames, wash_coefficients):
    """The slipstream's columns ``(3, n_p, n)`` of ``K`` (docs/model.md, equation 3.15):
    ``u_j += sum_p W[p, s] (e_j . d_p) w_p`` for the far-wake increases ``w_p``, when
    the weights and directions are shared by the lanes; else None."""
    weights, direction = wash_coefficients
    if not (_shared(weights, 2) and _shared(direction, 2)):
        return None
    n_p, n = weights.shape[:2]
    e = fr.e.reshape(fr.e.shape[:3])
    return jnp.einsum("jis,ps,ip->jps", e, weights.reshape(n_p, n), direction.reshape(3, n_p))


def surface_air_loads(s: SurfaceCoefficients, fr: SurfaceFrames, v_air, omega, rho,
                      one=None, act: SurfaceActuators | None = None, speed_of_sound=None,
                      wash=None):
    """Force and moment about the CG of a stack of surfaces (docs/model.md, equations
    3.1 and 3.6), as two 3-tuples of ``L``-shaped arrays.

    **Arguments:** `s`, `fr` with one element axis ``(n,)``; `v_air` (3 components
    ``L``) m/s, the air velocity relative to the CG in body axes; `omega` (3 components
    ``L``) rad/s; `rho` ``L`` kg/m^3; `one`: :func:`flightjax._physics.layout.keep`;
    `act`, `speed_of_sound`: as :func:`surface_force_s` (YASim's terms); `wash`:
    ``(n_p, *L)`` m/s the propellers' far-wake velocity increases (docs/model.md,
    equation 3.14), used where ``s.wash`` is set (the slipstream, equation 3.15).

    Each surface maps the body "twist" ``w = (v_air, -omega)`` to its air velocity
    ``u = K w`` and its force ``F`` back to the body loads ``K^T F`` with one 3 x 6 matrix
    ``K`` (:class:`SurfaceFrames`). When the frames are shared by the lanes (one aircraft,
    or controls shared by a batch) both are matrix products over the lanes, which XLA runs
    as GEMMs; otherwise they are elementwise sums of products, materialised once.
    """
    lanes = jnp.shape(v_air[0])
    K = _surface_matrix(fr)
    washed = s.wash is not None and wash is not None
    rate = s.rate
    if K is not None and rate is not None and not _shared(rate, 1):
        K = None  # per-lane rate factors: the elementwise form
    W = _wash_matrix(fr, s.wash) if washed and K is not None else None
    if K is not None and (W is not None or not washed):
        rows = [v_air[0], v_air[1], v_air[2], -omega[0], -omega[1], -omega[2]]
        Kw = K
        if rate is not None:  # the rate factor scales the rotation's columns (3.18)
            Kw = jnp.concatenate([K[:, :3], K[:, 3:] * rate.reshape(rate.shape[:1])], axis=1)
        if washed:  # the slipstream: more columns of K, the far-wake increases in w (3.15)
            rows += [wash[p] for p in range(wash.shape[0])]
            Kw = jnp.concatenate([Kw, W], axis=1)
        w = jnp.stack([jnp.broadcast_to(x, lanes) for x in rows])
        u = jnp.einsum("jks,k...->js...", Kw, w)                  # (3, n, *L)
        u = checkpoint_name(u, AIR_VELOCITY)
    else:
        e, m = fr.e, fr.m
        if washed:  # the slipstream's body velocity at each surface (3.15), (3, n, *L)
            weights, direction = s.wash
            d = [total(jnp.stack([weights[p] * (wash[p] * direction[i][p])[None]
                                  for p in range(wash.shape[0])]))
                 for i in range(3)]
        k_rate = 1.0 if rate is None else rate
        u = keep(jnp.stack([
            e[j][0] * v_air[0] + e[j][1] * v_air[1] + e[j][2] * v_air[2]
            - k_rate * (m[j][0] * omega[0] + m[j][1] * omega[1] + m[j][2] * omega[2])
            + ((e[j][0] * d[0] + e[j][1] * d[1] + e[j][2] * d[2]) if washed else 0.0)
            for j in range(3)]), one)
        u = checkpoint_name(u, AIR_VELOCITY)
    F, moment = surface_force_s(s, u, rho, act, speed_of_sound)
    if K is not None:
        G = jnp.einsum("jks,js...->k...", K, F)
    else:
        F = keep(F, one)
        G = jnp.stack([jnp.reshape(total(sum(M[j][i] * F[j] for j in range(3))), lanes)
                       for M in (e, m) for i in range(3)])
    # the six loads materialised together: one kernel, not one per component
    G = checkpoint_name(keep(jnp.reshape(G, (6,) + lanes), one), LOADS)
    tau = (G[3], G[4], G[5])
    if moment is not None:  # the surfaces' own pitching moments, about their span axes
        e_y = fr.e[1]
        tau = tuple(tau[i] + jnp.reshape(total(e_y[i] * moment), lanes) for i in range(3))
    return (G[0], G[1], G[2]), tau


# --------------------------------------------------------------------------- one surface


def _one(surface: Surface):
    """:class:`SurfaceCoefficients` of one surface or one stack, CG at the origin."""
    return prepare_surfaces(surface, jnp.zeros(3, surface.c0.dtype))


def stall_factor(surface: Surface, u_hat_s) -> jax.Array:
    """The stall factor ``f_s`` of docs/model.md, equation 3.4, for one surface.

    **Arguments:**

    - `surface`: one (unstacked) `Surface`.
    - `u_hat_s`: (3,) air flow direction in the surface frame. Only the ratio
      ``alpha = |u_z / u_x|`` and the signs of ``u_x``, ``u_z`` are used, so any positive
      multiple of the unit vector (e.g. the air velocity ``u_s`` itself) gives the same
      result. ``|u_x| <= tiny**0.25`` (about 1e-77 in float64) counts as edgewise.

    **Returns:** () the factor that multiplies ``cz * u_z``: ``c_s / (2 a_p)`` before the
    stall, 1 after it (and for edgewise flow ``u_x = 0`` and surfaces without stall), a
    smoothstep blend in between. Branch-free with finite gradients everywhere.
    """
    u = jnp.asarray(u_hat_s)
    return stall_factor_s(_one(surface), u[0], u[2])


def deflected_axes(surface: Surface, control_inputs=None) -> jax.Array:
    """``R_s`` (3, 3) of one surface after its control deflection (docs/model.md,
    equation 3.2): ``delta = control_gain @ control_inputs`` (rad);
    ``x' = cos(delta) x + sin(delta) z``, ``z' = -sin(delta) x + cos(delta) z``,
    ``y' = y``. `control_inputs` (4,) or None (none)."""
    fr = surface_frames(_one(surface), control_inputs)
    return fr.e.T


def surface_force(surface: Surface, air_velocity_b, density, control_inputs=None) -> jax.Array:
    """Aerodynamic force on one surface, in body axes (docs/model.md, equation 3.5).

    ``u = R_s^T v``, ``Q = rho |u|^2 / 2``,
    ``F_s = Q c0 ([u_x, u_y, cz f_s u_z] / |u| + [0, 0, cz0])``, ``F_b = R_s F_s``,
    finite (and zero) with finite gradients at zero wind.

    **Arguments:**

    - `surface`: one (unstacked) `Surface`.
    - `air_velocity_b`: (3,) m/s, velocity of the air relative to the surface, body axes.
    - `density`: () kg/m^3.
    - `control_inputs`: (4,) (elevator, aileron, rudder, flaps) or None for no deflection.

    **Returns:** (3,) N, force in body axes.
    """
    s = _one(surface)
    e = surface_frames(s, control_inputs).e
    v = jnp.asarray(air_velocity_b)
    u = [e[j][0] * v[0] + e[j][1] * v[1] + e[j][2] * v[2] for j in range(3)]
    F, _ = surface_force_s(s, u, density)
    return jnp.stack([sum(e[j][i] * F[j] for j in range(3)) for i in range(3)])


def surface_loads(
    surfaces: Surface, v_air_cg_b, omega_b, cg_b, density, control_inputs=None
) -> tuple[jax.Array, jax.Array]:
    """Total aerodynamic force and torque about the CG of an aircraft's stacked surfaces
    (docs/model.md, equations 3.1-3.6).

    Each surface sees ``v = v_air_cg_b - omega_b x (p_s - cg_b)``; the torque is
    ``sum (p_s - cg_b) x F_b``.

    **Arguments:**

    - `surfaces`: a stacked `Surface` (leaves with a leading ``(n,)`` axis); a single
      unstacked surface is accepted as a stack of one.
    - `v_air_cg_b`: (3,) m/s, air velocity relative to the CG, body axes
      (``R(q)^T wind_w - v_b``).
    - `omega_b`: (3,) rad/s, body angular velocity.
    - `cg_b`: (3,) m, CG position in body axes.
    - `density`: () kg/m^3.
    - `control_inputs`: (4,) (elevator, aileron, rudder, flaps), or None for zeros.

    **Returns:** `(force_b, torque_b)`, (3,) N and (3,) N m, body axes, torque about the CG.
    """
    if len(surfaces.batch_shape) == 0:
        surfaces = jax.tree.map(lambda x: x[None], surfaces)
    elif len(surfaces.batch_shape) != 1:
        raise val.InputError(
            f"surfaces: expected one stack of surfaces (leading shape (n,)), got leading "
            f"shape {surfaces.batch_shape}; vmap over extra batch axes"
        )
    s = prepare_surfaces(surfaces, cg_b)
    fr = surface_frames(s, control_inputs)
    F, tau = surface_air_loads(s, fr, jnp.asarray(v_air_cg_b), jnp.asarray(omega_b), density)
    return jnp.stack(F), jnp.stack(tau)
