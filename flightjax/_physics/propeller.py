"""Propellers: YASim's cruise-calibrated thrust and torque model (docs/model.md,
section 4.1).

A propeller is calibrated from one cruise point and described by three coefficients: the
zero-thrust advance ratio ``J0`` (m; ``J = v / omega``), the thrust scale ``F0`` (m^2) and
the peak efficiency ``eta_c``. With ``lambda = J / J0`` the efficiency curve is
``eta(lambda) = eta_c beta_n (lambda - lambda^(n+1))``, ``lambda_c = (n+1)^(-1/n)`` its peak
and ``beta_n = 1 / (lambda_c - lambda_c^(n+1))``; ``n = 8`` is the design note's model, ``n = 4``
the one YASim ships.

:func:`propeller_forces` evaluates every regime branch-free: static (``v <= 0``: ``J = 0``),
normal, thrust stall (``lambda < lambda_s``: thrust clamped), ``lambda = 1``, windmilling
(``lambda > 1``: mirrored through ``1/lambda``), stopped (``omega <= 0``: ``1/lambda = 0``)
and feathered (``J0`` large). Windmilling is evaluated through ``mu = 1/lambda = omega J0 / v``
directly, so ``omega = 0`` is an ordinary point, and the torque uses
``(1 - x) / (1 - x^n) = 1 / (1 + x + ... + x^(n-1))``, which has no singularity at ``x = 1``.

``J0`` must be > 0. The kernel is finite for every ``J0 > 0``; the design range is about
0 .. 100 (100 is the feather pitch). For ``J0 >> r`` the stall bound
``lambda_s = 1 - r / (4 J0)`` approaches 1 and float32 loses the difference once
``r / J0`` nears 1e-7 (``J0 / r`` of a few million): far outside that range.

YASim's shipped law (``law="yasim"``, docs/model.md section 4.6, equations 4.11-4.13) is a
variant selected by a static field: no ``lambda_s`` clamp but an optional take-off cap
``C_max`` on the thrust coefficient, and above ``lambda = 1`` the thrust continues its
straight line while the torque falls linearly to zero at ``lambda = 1.2``. The note's law
(``law="note"``, the default) is evaluated by exactly the code it always was.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _validation as v
from .layout import where

__all__ = ["Propeller", "propeller_forces", "efficiency_constants", "takeoff_thrust_cap",
           "LAWS", "YASIM_WINDMILL_LAMBDA", "slipstream_speed", "SLIPSTREAM_RADIUS_FRACTION"]

#: The propeller laws (the static field ``Propeller.law``).
LAWS = ("note", "yasim")

#: YASim's windmilling rule: the torque falls linearly from its value at ``lambda = 1`` to
#: zero here (docs/model.md, equation 4.12).
YASIM_WINDMILL_LAMBDA = 1.2


def efficiency_constants(n: int) -> tuple[float, float]:
    """``(lambda_c, beta_n)`` of the efficiency exponent ``n`` (a Python int).
    (docs/model.md, equation 4.1)

    ``lambda_c = (n+1)^(-1/n)`` is where ``lambda - lambda^(n+1)`` peaks, and
    ``beta_n = 1 / (lambda_c - lambda_c^(n+1))`` makes the peak of ``eta`` equal ``eta_c``.
    """
    lam_c = (n + 1.0) ** (-1.0 / n)
    return lam_c, 1.0 / (lam_c - lam_c ** (n + 1))


def _geometric_sum(x, n: int):
    """``1 + x + ... + x^(n-1)`` by Horner's rule (``n`` static)."""
    s = jnp.ones_like(x)
    for _ in range(n - 1):
        s = 1.0 + x * s
    return s


class Propeller(eqx.Module):
    """One propeller (or, after :meth:`stack`, several with a leading axis).
    (docs/model.md, section 4.1).

    Every coefficient is an array leaf; only the efficiency exponent `n` is static.

    - `position_b`: (3,) m, hub position in body FRD axes (from the reference point).
    - `axis_b`: (3,) unit thrust direction in body axes.
    - `spin`: () +1 if the propeller turns right-handed about `axis_b`, -1 if opposite.
    - `inertia`: () kg m^2, rotor moment of inertia about its axis.
    - `radius`: () m, the characteristic radius ``r`` (YASim's config radius; 0.75 of the
      tip radius is the conventional blade station).
    - `J0`: () m, zero-thrust advance ratio ``v / omega`` at the reference pitch.
    - `F0`: () m^2, thrust scale.
    - `eta_c`: () peak efficiency, in (0, 1].
    - `J0_fine`, `J0_coarse`: () m, pitch stops of the effective ``J0`` (see
      :mod:`flightjax.governor`); `J0_feather`: () m, the feathered ``J0`` (default 100).
    - `governor_gain`: () 1/s, constant-speed governor gain; 0 is a fixed-pitch propeller.
    - `omega_target`: () rad/s, the governor's default target speed.
    - `C_max`: () the take-off cap of the thrust coefficient ``C`` of YASim's law (equation
      4.11); ``inf`` (the default) is no cap. Only ``law="yasim"`` has one.
    - `gear_ratio`: () propeller speed / engine speed (YASim's ``gear-ratio``; default 1).
      The state is the propeller speed; the engine turns at ``omega / gear_ratio`` and
      drives the propeller with ``tau_e / gear_ratio`` (equation 4.14).
    - `manual_pitch`: () 1 for a manual-pitch propeller (YASim's ``manual-pitch``:
      ``J0_eff = J0 2^(2 - 4 p)`` from the pitch command ``p``, equation 4.15), else 0.
    - `n`: static int, the efficiency exponent (8: the note's model; 4: YASim's).
    - `law`: static str, ``"note"`` (equations 4.3-4.5) or ``"yasim"`` (4.11-4.13).

    `spin` may be 0: a contra-rotating pair (YASim's ``contra``), which puts neither an
    engine reaction nor rotor momentum on the airframe.
    """

    position_b: jax.Array
    axis_b: jax.Array
    spin: jax.Array
    inertia: jax.Array
    radius: jax.Array
    J0: jax.Array
    F0: jax.Array
    eta_c: jax.Array
    J0_fine: jax.Array
    J0_coarse: jax.Array
    J0_feather: jax.Array
    governor_gain: jax.Array
    omega_target: jax.Array
    C_max: jax.Array
    gear_ratio: jax.Array
    manual_pitch: jax.Array
    n: int = eqx.field(static=True, default=8)
    law: str = eqx.field(static=True, default="note")

    def __init__(self, *, J0, F0, radius, inertia, eta_c=0.85, position_b=(0.0, 0.0, 0.0),
                 axis_b=(1.0, 0.0, 0.0), spin=1.0, n: int | None = None, J0_fine=None,
                 J0_coarse=None, J0_feather=100.0, governor_gain=0.0, omega_target=0.0,
                 C_max=float("inf"), gear_ratio=1.0, manual_pitch=0.0, law: str = "note",
                 name: str = "prop"):
        """Build and validate a propeller from its model coefficients.

        `J0_fine` / `J0_coarse` default to ``J0 / 4`` and ``min(4 J0, J0_feather)``.
        `omega_target` must be > 0 when `governor_gain` > 0. `n` defaults to 8 for the
        note's law and 4 for YASim's. A finite `C_max` needs ``law="yasim"``. `name` is
        used in error messages only. See :meth:`from_cruise` for the calibration from
        cruise figures.
        """
        if law not in LAWS:
            raise v.InputError(f"{name}.law: must be one of {LAWS}, got {law!r}")
        if n is None:
            n = 4 if law == "yasim" else 8
        if not isinstance(n, int | np.integer) or isinstance(n, bool) or n < 2:
            raise v.InputError(f"{name}.n: must be an int >= 2, got {n!r}")
        scal = {}
        for key, val in [("inertia", inertia), ("radius", radius), ("J0", J0), ("F0", F0),
                         ("eta_c", eta_c), ("J0_feather", J0_feather), ("spin", spin),
                         ("governor_gain", governor_gain), ("omega_target", omega_target),
                         ("gear_ratio", gear_ratio), ("manual_pitch", manual_pitch)]:
            scal[key] = v.as_array(f"{name}.{key}", val, ())
        scal["C_max"] = v.as_array(f"{name}.C_max", C_max, (), finite=False)
        for key in ("inertia", "radius", "J0", "F0", "J0_feather", "gear_ratio", "C_max"):
            v.require_positive(f"{name}.{key}", scal[key])
        v.require_range(f"{name}.eta_c", scal["eta_c"], 0.0, 1.0, lo_open=True)
        v.require_nonnegative(f"{name}.governor_gain", scal["governor_gain"])
        v.require_nonnegative(f"{name}.omega_target", scal["omega_target"])
        if v.is_concrete(scal["spin"]) and float(abs(scal["spin"])) not in (0.0, 1.0):
            raise v.InputError(f"{name}.spin: must be +1 or -1 (or 0: a contra-rotating "
                               f"pair), got {float(scal['spin'])!r}")
        if (v.is_concrete(scal["manual_pitch"])
                and float(scal["manual_pitch"]) not in (0.0, 1.0)):
            raise v.InputError(f"{name}.manual_pitch: must be 0 or 1, got "
                               f"{float(scal['manual_pitch'])!r}")
        if (law == "note" and v.is_concrete(scal["C_max"])
                and np.isfinite(float(scal["C_max"]))):
            raise v.InputError(f"{name}.C_max: a take-off thrust cap is part of YASim's law "
                               f"(law='yasim'), got {float(scal['C_max'])!r} with law='note'")
        if (v.is_concrete(scal["governor_gain"]) and v.is_concrete(scal["omega_target"])
                and float(scal["governor_gain"]) > 0 and float(scal["omega_target"]) <= 0):
            raise v.InputError(f"{name}.omega_target: must be > 0 when governor_gain > 0, "
                               f"got {float(scal['omega_target'])!r}")
        pos = v.as_array(f"{name}.position_b", position_b, (3,))
        axis = v.as_array(f"{name}.axis_b", axis_b, (3,))
        v.require_unit_vector(f"{name}.axis_b", axis)
        if J0_fine is None:
            J0_fine = scal["J0"] / 4.0
        if J0_coarse is None:
            J0_coarse = jnp.minimum(4.0 * scal["J0"], scal["J0_feather"])
        fine = v.as_array(f"{name}.J0_fine", J0_fine, ())
        coarse = v.as_array(f"{name}.J0_coarse", J0_coarse, ())
        v.require_positive(f"{name}.J0_fine", fine)
        if all(v.is_concrete(x) for x in (fine, coarse, scal["J0_feather"])):
            if not float(fine) <= float(coarse) <= float(scal["J0_feather"]):
                raise v.InputError(
                    f"{name}.J0_coarse: must satisfy J0_fine <= J0_coarse <= J0_feather, got "
                    f"{float(fine)!r} <= {float(coarse)!r} <= {float(scal['J0_feather'])!r}")
        self.position_b = pos
        self.axis_b = axis
        self.J0_fine = fine
        self.J0_coarse = coarse
        for key, val in scal.items():
            setattr(self, key, val)
        self.n = int(n)
        self.law = law

    @classmethod
    def from_cruise(cls, v_cruise, omega_cruise, *, power_cruise, radius, density_cruise=None,
                    altitude_cruise=None, eta_cruise=0.85, inertia, n: int | None = None,
                    law: str = "note", name: str = "prop", **kwargs) -> Propeller:
        """Calibrate ``J0`` and ``F0`` from one cruise point (docs/model.md, equation 4.2).

        ``J0 = v_c / (omega_c lambda_c)`` and
        ``F0 = 2 eta_c P_c / (rho_c v_c (v_c^2 + (r omega_c)^2))``.
        At the cruise point the propeller then delivers thrust ``eta_c P_c / v_c`` and
        absorbs power ``P_c``.

        **Arguments:**

        - `v_cruise`: m/s, true airspeed along the axis at cruise, > 0.
        - `omega_cruise`: rad/s, propeller speed at cruise, > 0.
        - `power_cruise`: W, engine power absorbed at cruise, > 0.
        - `radius`: m, the characteristic radius ``r``, > 0.
        - `density_cruise`: kg/m^3, air density at cruise; or give
        - `altitude_cruise`: m (geometric), and the density comes from the standard
          atmosphere (:func:`flightjax.atmosphere.isa`). Exactly one of the two.
        - `eta_cruise`: peak efficiency ``eta_c`` in (0, 1].
        - `inertia`: kg m^2, rotor moment of inertia about its axis.
        - `n`: efficiency exponent (default 8 for the note's law, 4 for YASim's).
        - `law`: ``"note"`` or ``"yasim"`` (YASim's shipped law, equations 4.11-4.13; its
          calibration is the same (4.2), and a YASim file's cruise density is that of
          :func:`flightjax._physics.atmosphere.yasim_atmosphere` at its cruise altitude).
        - `kwargs`: the other fields of :class:`Propeller` (`position_b`, `axis_b`, `spin`,
          pitch stops, `governor_gain`, `C_max`, `gear_ratio`, ...). `omega_target`
          defaults to `omega_cruise`.

        **Returns:** a :class:`Propeller`.

        Raises :class:`InputError` when the thrust-stall bound ``lambda_s = 1 - r / (4 J0)``
        is not below ``lambda_c``, i.e. ``J0 >= r / (4 (1 - lambda_c))`` (about ``1.04 r`` for
        n = 8): the thrust clamp would then act at cruise and the cruise figures could not be
        reproduced. Use a larger characteristic radius (or a higher cruise propeller speed).
        YASim's law has no such clamp and no such check.
        """
        vc = v.as_array(f"{name}.v_cruise", v_cruise, ())
        wc = v.as_array(f"{name}.omega_cruise", omega_cruise, ())
        Pc = v.as_array(f"{name}.power_cruise", power_cruise, ())
        r = v.as_array(f"{name}.radius", radius, ())
        eta = v.as_array(f"{name}.eta_c", eta_cruise, ())
        for key, val in [("v_cruise", vc), ("omega_cruise", wc), ("power_cruise", Pc),
                         ("radius", r)]:
            v.require_positive(f"{name}.{key}", val)
        v.require_range(f"{name}.eta_c", eta, 0.0, 1.0, lo_open=True)
        if (density_cruise is None) == (altitude_cruise is None):
            raise v.InputError(f"{name}.density_cruise: give exactly one of density_cruise "
                               "and altitude_cruise")
        if density_cruise is None:
            from .atmosphere import isa

            alt = v.as_array(f"{name}.altitude_cruise", altitude_cruise, ())
            rho = v.concrete_jit(isa, alt).density
        else:
            rho = v.as_array(f"{name}.density_cruise", density_cruise, ())
        v.require_positive(f"{name}.density_cruise", rho)
        if law not in LAWS:
            raise v.InputError(f"{name}.law: must be one of {LAWS}, got {law!r}")
        if n is None:
            n = 4 if law == "yasim" else 8
        if not isinstance(n, int | np.integer) or isinstance(n, bool) or n < 2:
            raise v.InputError(f"{name}.n: must be an int >= 2, got {n!r}")
        lam_c, _ = efficiency_constants(int(n))
        J0 = vc / (wc * lam_c)
        F0 = 2.0 * eta * Pc / (rho * vc * (vc**2 + (r * wc) ** 2))
        if law == "note" and v.is_concrete(J0) and v.is_concrete(r):
            J0_max = float(r) / (4.0 * (1.0 - lam_c))
            if float(J0) >= J0_max:
                raise v.InputError(
                    f"{name}.radius: thrust stall at cruise: J0 = v_cruise / (omega_cruise "
                    f"lambda_c) = {float(J0):.6g} m must be < r / (4 (1 - lambda_c)) = "
                    f"{J0_max:.6g} m (radius {float(r):.6g} m); increase the radius or the "
                    "cruise propeller speed")
        kwargs.setdefault("omega_target", wc)
        return cls(J0=J0, F0=F0, radius=r, inertia=inertia, eta_c=eta, n=int(n), law=law,
                   name=name, **kwargs)

    @staticmethod
    def stack(propellers) -> Propeller:
        """Stack propellers (same `n`) into one whose leaves have a leading (n_props,) axis."""
        propellers = list(propellers)
        if propellers and all(isinstance(p, Propeller) for p in propellers):
            # static fields: equal, or the leaves cannot be stacked
            for field, what in (("n", "the exponent n"), ("law", "the law")):
                values = {getattr(p, field) for p in propellers}
                if len(values) != 1:
                    raise v.InputError(f"propellers: all must share {what}, got "
                                       f"{sorted(values)}")
        return v.stack_modules(Propeller, propellers, "propellers", "propeller")


def propeller_forces(propeller: Propeller, v_axial, omega, density, *, J0=None):
    """Thrust and aerodynamic torque of one propeller, in every regime (docs/model.md,
    equations 4.3-4.5).

    **Arguments:**

    - `propeller`: a single (unstacked) :class:`Propeller`.
    - `v_axial`: () m/s, airspeed along the thrust axis, positive when the propeller moves
      forward along its axis (inflow from the front).
    - `omega`: () rad/s, propeller speed; values <= 0 are treated as 0 (stopped).
    - `density`: () kg/m^3, air density.
    - `J0`: () m, optional effective ``J0`` (variable pitch) replacing ``propeller.J0``.

    **Returns:** ``(thrust, torque)``: () N along the axis (negative: drag), and () N m,
    the aerodynamic torque opposing the rotation (negative: the air drives the rotor).

    With ``propeller.law == "yasim"`` this is YASim's law (docs/model.md, equations
    4.11-4.13), where `omega` <= 0.001 rad/s counts as 0.001 (YASim's floor) and the
    ``V^2`` of the dynamic pressure takes the raw `omega` and `v_axial`.
    """
    if propeller.law == "yasim":
        return _yasim_forces(propeller, v_axial, omega, density,
                             propeller.J0 if J0 is None else J0)
    lam_c, beta = efficiency_constants(propeller.n)
    J0 = propeller.J0 if J0 is None else J0
    r, F0, eta_c = propeller.radius, propeller.F0, propeller.eta_c
    # omega < 0 is treated as 0 and v < 0 as J = 0; at exactly 0 the derivative is the
    # one-sided one from the positive side.
    w = where(omega >= 0, omega, 0.0)
    vp = where(v_axial >= 0, v_axial, 0.0)
    wJ0 = w * J0
    # Speeds below tiny**(1/4) (1e-77 m/s in float64, 3e-10 in float32) count as zero in
    # the denominators: the derivative of vp / wJ0 is vp / wJ0^2, and wJ0^2 must not
    # underflow to 0 (that gave 0/0 = nan gradients at 1e-300 m/s). Both speeds that small
    # is the static point (x = 0); the forces there are O(tiny**(1/2)) either way.
    tiny = jnp.finfo(jnp.result_type(vp, wJ0)).tiny ** 0.25
    windmill = (vp > wJ0) & (vp > tiny)  # lambda > 1 (includes omega = 0 with v > 0)
    # Normal side: x = lambda = v / (omega J0); windmilling: x = 1/lambda = omega J0 / v.
    # Each division gets a safe denominator where the other branch is selected.
    static = windmill | (wJ0 <= tiny)
    lam = where(static, 0.0, vp / where(static, 1.0, wJ0))
    mu = wJ0 / where(windmill, vp, 1.0)
    x = where(windmill, mu, lam)  # in [0, 1]
    lam_s = 1.0 - 0.25 * r / J0
    stalled = x < lam_s
    x_st = where(stalled, x, 0.0)  # keeps 1 - x_st^n > 0 in the unused branch
    ratio = where(stalled, (1.0 - lam_s) / (1.0 - x_st**propeller.n),
                  1.0 / _geometric_sum(x, propeller.n))  # (1 - max(x, lam_s)) / (1 - x^n)
    half_rho_V2_F0 = 0.5 * density * (v_axial**2 + (r * w) ** 2) * F0
    thrust_x = half_rho_V2_F0 * (1.0 - jnp.maximum(x, lam_s)) / (1.0 - lam_c)
    torque_scale = half_rho_V2_F0 * J0 / (eta_c * beta * (1.0 - lam_c))
    torque_x = torque_scale * ratio
    torque_1 = torque_scale / propeller.n  # tau(1): ratio(1) = 1/n
    thrust = where(windmill, -thrust_x, thrust_x)
    torque = where(windmill, 2.0 * torque_1 - torque_x, torque_x)
    return thrust, torque


def _yasim_forces(propeller: Propeller, v_axial, omega, density, J):
    """YASim 2020.3's propeller law (docs/model.md, equations 4.11-4.13), branch-free."""
    n = propeller.n
    lam_c, beta = efficiency_constants(n)
    r, F0, eta_c = propeller.radius, propeller.F0, propeller.eta_c
    half_rho_V2_F0 = 0.5 * density * (v_axial**2 + (r * omega) ** 2) * F0  # raw v, omega
    vp = jnp.maximum(v_axial, 0.0)
    w = jnp.maximum(omega, 0.001)  # YASim's floor: a finite denominator everywhere
    lam = (vp / w) / J  # YASim's order of operations (its lambda == 1 test is exact)
    # YASim moves lambda = 1 exactly to 0.9999 (its thrust / gamma is 0/0 there): the same
    # value, with the derivative of lambda itself (the geometric sum below has no pole)
    lam = where(lam == 1.0, lam - 1e-4, lam)
    C = (1.0 - lam) / (1.0 - lam_c)
    capped = C > propeller.C_max
    C_cap = where(capped, propeller.C_max, 1.0)  # no inf in the unselected branch
    C = where(capped, C_cap, C)
    thrust = half_rho_V2_F0 * C
    torque_scale = half_rho_V2_F0 * J / (eta_c * beta * (1.0 - lam_c))
    # lambda <= 1: torque = thrust / gamma, gamma = (eta_c beta / J)(1 - lambda^n); uncapped
    # that is torque_scale / (1 + lambda + ... + lambda^(n-1)) (no 0/0 at lambda = 1)
    x = jnp.minimum(lam, 1.0)
    normal = torque_scale / _geometric_sum(x, n)
    lam_cap = where(capped, lam, 0.0)  # capped implies lambda < 1
    capped_torque = (half_rho_V2_F0 * C_cap * J
                     / (eta_c * beta * (1.0 - lam_cap**n)))
    # lambda > 1: from tau(1) = torque_scale / n down to 0 at YASIM_WINDMILL_LAMBDA, linearly
    windmill = lam > 1.0
    falling = 1.0 - (lam - 1.0) / (YASIM_WINDMILL_LAMBDA - 1.0)
    torque = where(windmill, torque_scale / n * falling,
                   where(capped, capped_torque, normal))
    return thrust, torque


def takeoff_thrust_cap(propeller: Propeller, power, omega, density=1.225):
    """YASim's take-off cap ``C_max`` of the thrust coefficient (docs/model.md, equation
    4.11): the ``C`` at which the static torque at `omega` equals ``power / omega``,
    evaluated at the design pitch ``J0`` and sea-level density.

    **Arguments:** `propeller` (its `J0`, `F0`, `radius`, `eta_c`, `n`); `power`: W,
    YASim's ``takeoff-power``; `omega`: rad/s, ``takeoff-rpm`` as a propeller speed;
    `density`: kg/m^3 (YASim: 1.225).

    **Returns:** () ``C_max = (P0 / omega0) (eta_c beta / J0) / (rho/2 (r omega0)^2 F0)``,
    for :class:`Propeller`'s `C_max` (jnp: differentiable in every argument).
    """
    _, beta = efficiency_constants(propeller.n)
    gamma0 = propeller.eta_c * beta / propeller.J0
    return (power / omega) * gamma0 / (0.5 * density * (propeller.radius * omega) ** 2
                                       * propeller.F0)


#: The characteristic radius ``r`` of a :class:`Propeller` as a fraction of its tip radius
#: (the conventional 0.75 blade station): the slipstream's disk area is
#: ``pi (r / SLIPSTREAM_RADIUS_FRACTION)^2`` (docs/model.md, equation 3.14).
SLIPSTREAM_RADIUS_FRACTION = 0.75


def slipstream_speed(thrust, v_axial, density, radius):
    """The far-wake velocity increase ``2 v_i`` of a propeller by momentum theory
    (docs/model.md, equation 3.14), elementwise.

    ``T = 2 rho A v_i (V + v_i)`` gives the far-wake speed
    ``V_j = V + 2 v_i = sqrt(V^2 + 2 T / (rho A))``, and the increase is evaluated as
    ``2 v_i = c / (V + sqrt(V^2 + c))``, ``c = 2 T / (rho A)`` (no cancellation at small
    thrust), with the disk area ``A = pi (radius / 0.75)^2`` (`radius` is the
    characteristic radius, 0.75 of the tip). Negative thrust (a windmilling propeller)
    counts as 0 (no slipstream; momentum theory does not hold in the windmill state), a
    negative axial speed as 0 (the static formula ``2 v_i = sqrt(2 T / (rho A))``); where
    ``V^2 + c`` is below ``tiny**(1/2)`` (no thrust at rest) the increase is 0 with zero
    gradients (docs/model.md, section 7).

    **Arguments:** `thrust` N, `v_axial` m/s (positive moving along the axis), `density`
    kg/m^3 (> 0), `radius` m (> 0), broadcastable.

    **Returns:** ``2 v_i`` m/s, >= 0.
    """
    dtype = jnp.result_type(thrust, v_axial, density, radius, float)
    t = where(thrust > 0, thrust, 0.0)
    vp = where(v_axial > 0, v_axial, 0.0)
    disk = jnp.pi * (radius * (1.0 / SLIPSTREAM_RADIUS_FRACTION)) ** 2
    c = 2.0 * t / (density * disk)
    s = vp * vp + c
    flowing = s > jnp.finfo(dtype).tiny ** 0.5
    v_jet = jnp.sqrt(where(flowing, s, 1.0))
    return where(flowing, c / where(flowing, vp + v_jet, 1.0), 0.0)
