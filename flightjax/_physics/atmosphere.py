"""International Standard Atmosphere (U.S. Standard Atmosphere 1976), from its formulas
(docs/model.md, section 5).

Seven layers of constant lapse rate up to 84.852 km geopotential altitude (the first two,
troposphere to 11 km and the isothermal layer to 20 km, are what flight needs; the rest
come for free). Below 0 m the troposphere is extended; above the last layer, the last layer
is. Every output is differentiable in the altitude (the layer boundaries are C0 in
temperature and C1 in pressure).

The layers are defined in *geopotential* altitude ``H``. The state of an aircraft carries
geometric height ``Z = -p_w[2]``; :func:`isa` converts ``Z -> H = r0 Z / (r0 + Z)``
(``r0 = 6356766 m``) unless called with ``geopotential=True``. The two differ by 0.3 %
at 20 km, which is 1 % in pressure.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .layout import where

__all__ = ["Atmosphere", "Air", "isa", "density", "geopotential_altitude", "G0",
           "yasim_atmosphere", "YASIM_R_AIR"]

G0 = 9.80665  # m/s^2, standard gravity
R_STAR = 8.31432  # N m / (mol K), the 1976 standard's gas constant
M0 = 0.0289644  # kg/mol, mean molar mass of air
R_AIR = R_STAR / M0  # J / (kg K)
GAMMA = 1.4
R0_EARTH = 6356766.0  # m, effective earth radius for geopotential altitude

_H_BASE = np.array([0.0, 11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0])
_LAPSE = np.array([-0.0065, 0.0, 0.001, 0.0028, 0.0, -0.0028, -0.002])  # K/m


def _layer_bases():
    T = [288.15]
    p = [101325.0]
    for k in range(len(_H_BASE) - 1):
        dh = _H_BASE[k + 1] - _H_BASE[k]
        L = _LAPSE[k]
        T_next = T[k] + L * dh
        if L == 0.0:
            p_next = p[k] * np.exp(-G0 * dh / (R_AIR * T[k]))
        else:
            p_next = p[k] * (T_next / T[k]) ** (-G0 / (R_AIR * L))
        T.append(T_next)
        p.append(p_next)
    return np.array(T), np.array(p)


_T_BASE, _P_BASE = _layer_bases()


class Atmosphere(eqx.Module):
    """Air properties; every field has the shape of the altitude given (``()`` for one).
    (docs/model.md, equation 5.3)

    - `temperature`: K
    - `pressure`: Pa
    - `density`: kg/m^3
    - `speed_of_sound`: m/s
    """

    temperature: jnp.ndarray
    pressure: jnp.ndarray
    density: jnp.ndarray
    speed_of_sound: jnp.ndarray


def geopotential_altitude(z_geometric):
    """Geopotential altitude ``H = r0 Z / (r0 + Z)`` (m) of a geometric altitude ``Z`` (m).
    (docs/model.md, equation 5.1)."""
    return R0_EARTH * z_geometric / (R0_EARTH + z_geometric)


def isa(altitude_m, *, geopotential: bool = False) -> Atmosphere:
    """Standard-atmosphere temperature, pressure, density and speed of sound
    (docs/model.md, section 5, equations 5.1-5.3).

    **Arguments:**

    - `altitude_m`: altitude above mean sea level, m, any shape. Geometric by default.
    - `geopotential`: if True, `altitude_m` is geopotential altitude (the ICAO tables'
      argument, and what the standard's figures at 11 km refer to).

    **Returns:** an :class:`Atmosphere` of arrays with the shape of `altitude_m`.

    Elementwise: the layer is chosen by comparisons and selects (no search, no gathers),
    and the power law is written ``exp(c log(T / T_b))``, so the kernel vectorises over
    any shape (XLA:CPU calls a scalar library function for a general power).
    """
    z = jnp.asarray(altitude_m)
    if not jnp.issubdtype(z.dtype, jnp.floating):
        z = z.astype(jnp.result_type(float))
    h = z if geopotential else geopotential_altitude(z)
    dtype = h.dtype
    hb, Tb, pb, L = (jnp.asarray(a[0], dtype) for a in (_H_BASE, _T_BASE, _P_BASE, _LAPSE))
    for k in range(1, len(_H_BASE)):
        above = h >= _H_BASE[k]
        hb = where(above, jnp.asarray(_H_BASE[k], dtype), hb)
        Tb = where(above, jnp.asarray(_T_BASE[k], dtype), Tb)
        pb = where(above, jnp.asarray(_P_BASE[k], dtype), pb)
        L = where(above, jnp.asarray(_LAPSE[k], dtype), L)
    dh = h - hb
    T = Tb + L * dh
    isothermal = L == 0.0
    # Double where: the power-law branch gets a harmless lapse rate where the layer is
    # isothermal, so neither branch produces a NaN that could reach a gradient.
    L_safe = where(isothermal, 1.0, L)
    T_ratio = where(isothermal, 1.0, T / Tb)
    p_power = pb * jnp.exp((-G0 / (R_AIR * L_safe)) * jnp.log(T_ratio))
    p_iso = pb * jnp.exp(-G0 * where(isothermal, dh, 0.0) / (R_AIR * Tb))
    p = where(isothermal, p_iso, p_power)
    rho = p / (R_AIR * T)
    a = jnp.sqrt(GAMMA * R_AIR * T)
    return Atmosphere(temperature=T, pressure=p, density=rho, speed_of_sound=a)


class Air(NamedTuple):
    """The air an engine or a jet works in (docs/model.md, equation 5.3): each field
    lane-shaped (``()`` for one aircraft) or broadcastable.

    - `density`: kg/m^3
    - `pressure`: Pa
    - `temperature`: K
    """

    density: jnp.ndarray
    pressure: jnp.ndarray
    temperature: jnp.ndarray


def density(altitude_m):
    """Air density, kg/m^3, of the standard atmosphere at geometric altitude (m), any
    shape (:func:`isa`'s density). (docs/model.md, equation 5.3)"""
    return isa(altitude_m).density


# --------------------------------------------------------------------------- YASim's table

#: J/(kg K), the gas constant of YASim's Atmosphere (density from pressure and temperature).
YASIM_R_AIR = 287.058

# YASim 2020.3's standard atmosphere (altitude m, T K, p Pa, rho kg/m^3): the rows of its
# fixed table (behaviour documented in the YASim propulsion specification; values checked
# against the 2020.3.16 binary by the prototype's author).
_YASIM_TABLE = np.array([
    (-900.0, 293.91, 111679.0, 1.32353), (0.0, 288.11, 101325.0, 1.22500),
    (900.0, 282.31, 90971.0, 1.12260), (1800.0, 276.46, 81494.0, 1.02690),
    (2700.0, 270.62, 72835.0, 0.93765), (3600.0, 264.77, 64939.0, 0.85445),
    (4500.0, 258.93, 57752.0, 0.77704), (5400.0, 253.09, 51226.0, 0.70513),
    (6300.0, 247.25, 45311.0, 0.63845), (7200.0, 241.41, 39963.0, 0.57671),
    (8100.0, 235.58, 35140.0, 0.51967), (9000.0, 229.74, 30800.0, 0.46706),
    (9900.0, 223.91, 26906.0, 0.41864), (10800.0, 218.08, 23422.0, 0.37417),
    (11700.0, 216.66, 20335.0, 0.32699), (12600.0, 216.66, 17654.0, 0.28388),
    (13500.0, 216.66, 15327.0, 0.24646), (14400.0, 216.66, 13308.0, 0.21399),
    (15300.0, 216.66, 11555.0, 0.18580), (16200.0, 216.66, 10033.0, 0.16133),
    (17100.0, 216.66, 8712.0, 0.14009), (18000.0, 216.66, 7565.0, 0.12165),
    (18900.0, 216.66, 6570.0, 0.10564), (19812.0, 216.66, 5644.0, 0.09073),
    (20726.0, 217.23, 4884.0, 0.07831), (21641.0, 218.39, 4235.0, 0.06755),
    (22555.0, 219.25, 3668.0, 0.05827), (23470.0, 220.12, 3182.0, 0.05035),
    (24384.0, 220.98, 2766.0, 0.04360), (25298.0, 221.84, 2401.0, 0.03770),
    (26213.0, 222.71, 2087.0, 0.03265), (27127.0, 223.86, 1814.0, 0.02822),
    (28042.0, 224.73, 1581.0, 0.02450), (28956.0, 225.59, 1368.0, 0.02112),
    (29870.0, 226.45, 1196.0, 0.01839), (30785.0, 227.32, 1044.0, 0.01599),
])


def yasim_atmosphere(altitude_m) -> Atmosphere:
    """YASim's standard atmosphere: linear interpolation in its fixed table of rows from
    -900 m to 30785 m, the end segments extrapolated (no clamp). (docs/model.md,
    equation 5.4)

    **Arguments:** `altitude_m`: m, any shape (YASim makes no geometric/geopotential
    distinction).

    **Returns:** an :class:`Atmosphere` (K, Pa, kg/m^3 as tabulated; the speed of sound from
    ``sqrt(1.4 R T)`` with YASim's ``R = 287.058``). Elementwise (comparisons and selects),
    differentiable in the altitude (piecewise linear: kinks at the rows).
    """
    z = jnp.asarray(altitude_m)
    if not jnp.issubdtype(z.dtype, jnp.floating):
        z = z.astype(jnp.result_type(float))
    dtype = z.dtype
    table = jnp.asarray(_YASIM_TABLE, dtype)
    # segment k joins rows k and k+1; above row k (k >= 1) the segment moves up, so the
    # first segment also extrapolates below -900 m and the last one above 30785 m
    k = jnp.sum(z[..., None] >= table[1:-1, 0], axis=-1)
    lo = tuple(table[:, i][k] for i in range(4))
    hi = tuple(table[:, i][k + 1] for i in range(4))
    f = (z - lo[0]) / (hi[0] - lo[0])
    T, p, rho = (lo[i] + f * (hi[i] - lo[i]) for i in (1, 2, 3))
    return Atmosphere(temperature=T, pressure=p, density=rho,
                      speed_of_sound=jnp.sqrt(GAMMA * YASIM_R_AIR * T))
