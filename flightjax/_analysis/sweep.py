"""Stall sweeps: lift, drag and moment coefficients of surfaces over angle of attack.

:func:`polar` evaluates one surface, or the stacked surfaces of an aircraft about a given CG,
over a grid of angles of attack (and optionally sideslip), and maps that over any number
of leading batch axes of coefficient sets (e.g. 64 stall peaks x 16 stall widths), all in
ONE compiled call. :func:`polar_summary` reduces each curve to CL_max, the angle of CL_max,
the lift-curve slope at zero and CD_min; :func:`polar_table` prints one curve as text.

Wind axes: for angle of attack ``alpha`` and sideslip ``beta`` the air velocity relative
to the aircraft, in body axes, is ``v_air_b = -V (cos a cos b, sin b, sin a cos b)``.
Drag ``D`` is the force along the airflow (positive backwards), side force ``Y`` along
``y_w = (-cos a sin b, cos b, -sin a sin b)``, lift ``L`` perpendicular to the flow in the
body x-z plane, positive up (towards ``-z_b`` at ``alpha = 0``). Moments are body-axis
(roll ``l`` about +x_b, pitch ``m`` about +y_b nose-up, yaw ``n`` about +z_b) about `cg_b`.
``CL = L / (Q S)``, ``CD``, ``CY`` likewise, ``Cm = m / (Q S c)``, ``Cl = l / (Q S b)``,
``Cn = n / (Q S b)``, with ``Q = rho V^2 / 2``; the model has no Reynolds or Mach effects,
so the coefficients do not depend on ``V`` or ``rho``.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _validation as val
from .._physics.surface import Surface, surface_loads

__all__ = ["Polar", "PolarSummary", "polar", "polar_summary", "polar_table"]


class Polar(eqx.Module):
    """Coefficient curves over angle of attack.

    Shapes: ``alpha`` (n_alpha,) rad; ``beta`` () or (n_beta,) rad; each coefficient
    ``(*batch, n_alpha)`` for scalar ``beta`` or ``(*batch, n_beta, n_alpha)``.
    """

    alpha: jax.Array
    beta: jax.Array
    CL: jax.Array
    CD: jax.Array
    CY: jax.Array
    Cl: jax.Array
    Cm: jax.Array
    Cn: jax.Array

    def curve(self, index) -> Polar:
        """The curve(s) at batch `index` (an int or tuple of ints), e.g. ``p.curve((3, 5))``."""
        index = index if isinstance(index, tuple) else (index,)
        return dataclasses.replace(self, **{k: getattr(self, k)[index]
                                            for k in _COEFFICIENTS})


_COEFFICIENTS = ("CL", "CD", "CY", "Cl", "Cm", "Cn")


class PolarSummary(eqx.Module):
    """Per-curve figures, each of shape ``Polar.CL.shape[:-1]``.

    - `CL_max`: largest lift coefficient on the grid.
    - `alpha_CL_max`: rad, the grid angle where it occurs (first one on ties).
    - `CL_alpha`: per rad, least-squares slope of CL over ``|alpha| <= slope_range``.
    - `CL_0`: lift coefficient of that fit at ``alpha = 0``.
    - `CD_min`: smallest drag coefficient on the grid.
    - `alpha_CD_min`: rad, the grid angle where it occurs.
    """

    CL_max: jax.Array
    alpha_CL_max: jax.Array
    CL_alpha: jax.Array
    CL_0: jax.Array
    CD_min: jax.Array
    alpha_CD_min: jax.Array


def _coefficients(surfaces, alpha, beta, cg_b, control_inputs, refs):
    """CL, CD, CY, Cl, Cm, Cn of one configuration at one (alpha, beta)."""
    ref_area, ref_chord, ref_span, airspeed, density = refs
    ca, sa, cb, sb = jnp.cos(alpha), jnp.sin(alpha), jnp.cos(beta), jnp.sin(beta)
    x_w = jnp.stack([ca * cb, sb, sa * cb])
    y_w = jnp.stack([-ca * sb, cb, -sa * sb])
    z_w = jnp.stack([-sa, jnp.zeros_like(sa), ca])
    omega_b = jnp.zeros(3, dtype=x_w.dtype)
    F_b, tau_b = surface_loads(surfaces, -airspeed * x_w, omega_b, cg_b, density, control_inputs)
    qs = 0.5 * density * airspeed**2 * ref_area
    return (
        -(F_b @ z_w) / qs,
        -(F_b @ x_w) / qs,
        (F_b @ y_w) / qs,
        tau_b[0] / (qs * ref_span),
        tau_b[1] / (qs * ref_chord),
        tau_b[2] / (qs * ref_span),
    )


def _polar_one(surfaces, alpha, beta, cg_b, control_inputs, refs):
    """Coefficient curves of ONE configuration: 6 arrays of shape ([n_beta,] n_alpha)."""
    over_alpha = jax.vmap(_coefficients, in_axes=(None, 0, None, None, None, None))
    if beta.ndim == 0:
        return over_alpha(surfaces, alpha, beta, cg_b, control_inputs, refs)
    over_beta = jax.vmap(over_alpha, in_axes=(None, None, 0, None, None, None))
    return over_beta(surfaces, alpha, beta, cg_b, control_inputs, refs)


@eqx.debug.assert_max_traces(max_traces=None)  # counts traces: eqx.debug.get_num_traces
def _polar_traced(surfaces, alpha, beta, cg_b, control_inputs, refs, *, batch_ndim):
    batch = surfaces.batch_shape[:batch_ndim]
    cg_b = jnp.broadcast_to(cg_b, batch + (3,))
    control_inputs = jnp.broadcast_to(control_inputs, batch + (4,))

    def one(s, cg, u):
        return _polar_one(s, alpha, beta, cg, u, refs)

    fn = one
    for _ in range(batch_ndim):
        fn = jax.vmap(fn)
    return fn(surfaces, cg_b, control_inputs)


_polar_jit = jax.jit(_polar_traced, static_argnames=("batch_ndim",))


def polar(
    surfaces: Surface,
    alpha,
    beta=0.0,
    *,
    batch_ndim: int = 0,
    cg_b=None,
    ref_area=1.0,
    ref_chord=1.0,
    ref_span=1.0,
    control_inputs=None,
    airspeed=1.0,
    density=1.0,
) -> Polar:
    """Coefficient curves of a surface or an aircraft's surfaces: one compiled call.

    **Arguments:**

    - `surfaces`: a single `Surface` or a stack (leading ``(n_surfaces,)`` axis, summed
      over), with `batch_ndim` further leading batch axes of coefficient sets: leaf shapes
      ``(*batch, [n_surfaces,] ...)``. Build a batch with ``jax.vmap`` of a constructor.
    - `alpha`: (n_alpha,) rad, angles of attack.
    - `beta`: () or (n_beta,) rad, sideslip angle(s).
    - `batch_ndim`: number of leading batch axes (static).
    - `cg_b`: (3,) or (*batch, 3) m, moment reference (the CG), body axes; default the
      reference point (0, 0, 0).
    - `ref_area`, `ref_chord`, `ref_span`: reference area S (m^2), chord c and span b (m);
      default 1 (coefficients per unit area and length).
    - `control_inputs`: (4,) or (*batch, 4) (elevator, aileron, rudder, flaps); default 0.
    - `airspeed`, `density`: V (m/s) and rho (kg/m^3) of the evaluation. The coefficients
      do not depend on them (offered to check exactly that).

    **Returns:** a `Polar` with coefficients of shape ``(*batch, [n_beta,] n_alpha)``.

    Compiled once per combination of shapes and `batch_ndim`; new values do not retrace.
    Differentiable w.r.t. every argument except `batch_ndim`.
    """
    args = polar_inputs(surfaces, alpha, beta, batch_ndim=batch_ndim, cg_b=cg_b,
                        ref_area=ref_area, ref_chord=ref_chord, ref_span=ref_span,
                        control_inputs=control_inputs, airspeed=airspeed, density=density)
    curves = _polar_jit(surfaces, *args, batch_ndim=batch_ndim)
    return Polar(args[0], args[1], *curves)


def polar_inputs(surfaces, alpha, beta=0.0, *, batch_ndim=0, cg_b=None, ref_area=1.0,
                 ref_chord=1.0, ref_span=1.0, control_inputs=None, airspeed=1.0, density=1.0):
    """The arguments of :func:`polar`, checked (an :class:`InputError` naming the field)
    and as arrays: ``(alpha, beta, cg_b, control_inputs, (ref_area, ref_chord, ref_span,
    airspeed, density))``."""
    dt = val.float_dtype()
    alpha = val.as_array("alpha", alpha, (None,))
    beta = val.as_array("beta", beta)
    if beta.ndim > 1:
        raise val.InputError(f"beta: expected a scalar or shape (N,), got {tuple(beta.shape)}")
    n_config = len(surfaces.batch_shape) - batch_ndim
    if batch_ndim < 0 or n_config not in (0, 1):
        raise val.InputError(
            f"surfaces: leading shape {surfaces.batch_shape} with batch_ndim={batch_ndim} "
            "leaves neither a single surface nor one stack per configuration"
        )
    cg_b = jnp.zeros(3, dt) if cg_b is None else val.as_array("cg_b", cg_b)
    controls = jnp.zeros(4, dt) if control_inputs is None else val.as_array(
        "control_inputs", control_inputs
    )
    refs = []
    for label, x in (("ref_area", ref_area), ("ref_chord", ref_chord), ("ref_span", ref_span),
                     ("airspeed", airspeed), ("density", density)):
        x = val.as_array(label, x, ())
        val.require_positive(label, x)
        refs.append(x)
    return alpha, beta, cg_b, controls, tuple(refs)


def polar_summary(curves: Polar, *, slope_range=np.deg2rad(2.0)) -> PolarSummary:
    """Per-curve summary figures of a `Polar` (any batch shape).

    **Arguments:**

    - `curves`: a `Polar`.
    - `slope_range`: rad; the lift-curve slope is the least-squares line through the grid
      points with ``|alpha| <= slope_range`` (to a relative 1e-9, so that a point on the
      edge counts on every machine; at least two are needed). For a symmetric
      grid this is a central difference at 0 when only the two neighbours of 0 are used.

    **Returns:** a `PolarSummary`; CL_max and CD_min are grid values (refine the grid for
    more precision).
    """
    alpha = curves.alpha
    # a grid point on the window's edge counts, whatever its last bits (a 1-degree grid
    # built by a compiled linspace puts 2 deg at 2.000000000000007 deg on some CPUs)
    w = (jnp.abs(alpha) <= slope_range * (1 + 1e-9)).astype(curves.CL.dtype)
    if val.is_concrete(w) and float(np.sum(np.asarray(w))) < 2:
        raise val.InputError(
            f"slope_range: need at least two angles with |alpha| <= {float(slope_range):.4g} "
            "rad for the lift-curve slope"
        )
    a_mean = jnp.sum(w * alpha) / jnp.sum(w)
    da = w * (alpha - a_mean)
    cl_mean = jnp.sum(w * curves.CL, axis=-1) / jnp.sum(w)
    slope = jnp.sum(da * curves.CL, axis=-1) / jnp.sum(da * (alpha - a_mean))
    i_max = jnp.argmax(curves.CL, axis=-1)
    i_min = jnp.argmin(curves.CD, axis=-1)
    return PolarSummary(
        CL_max=jnp.max(curves.CL, axis=-1),
        alpha_CL_max=alpha[i_max],
        CL_alpha=slope,
        CL_0=cl_mean - slope * a_mean,
        CD_min=jnp.min(curves.CD, axis=-1),
        alpha_CD_min=alpha[i_min],
    )


def polar_table(curves: Polar) -> str:
    """One curve as a text table: alpha (deg), CL, CD, Cm, one row per angle.

    **Arguments:** `curves`: a `Polar` of ONE curve (coefficients of shape (n_alpha,));
    select one curve of a batched polar first with :meth:`Polar.curve`.

    **Returns:** the table as a string, with a header line and one line per angle.
    """
    cl = np.asarray(curves.CL)
    if cl.ndim != 1:
        raise val.InputError(
            f"polar_table: expected one curve (CL of shape (n_alpha,)), got shape {cl.shape}"
        )
    cols = [np.rad2deg(np.asarray(curves.alpha)), cl, np.asarray(curves.CD), np.asarray(curves.Cm)]
    lines = [f"{'alpha_deg':>10} {'CL':>12} {'CD':>12} {'Cm':>12}"]
    for a, l, d, m in zip(*cols, strict=True):
        lines.append(f"{a:10.3f} {l:12.6f} {d:12.6f} {m:12.6f}")
    return "\n".join(lines) + "\n"
