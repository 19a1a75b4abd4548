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

import jax.numpy as jnp
import numpy as np

__all__ = ["Atmosphere", "isa", "density", "geopotential_altitude", "G0"]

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


class Atmosphere(NamedTuple):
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
        hb = jnp.where(above, jnp.asarray(_H_BASE[k], dtype), hb)
        Tb = jnp.where(above, jnp.asarray(_T_BASE[k], dtype), Tb)
        pb = jnp.where(above, jnp.asarray(_P_BASE[k], dtype), pb)
        L = jnp.where(above, jnp.asarray(_LAPSE[k], dtype), L)
    dh = h - hb
    T = Tb + L * dh
    isothermal = L == 0.0
    # Double where: the power-law branch gets a harmless lapse rate where the layer is
    # isothermal, so neither branch produces a NaN that could reach a gradient.
    L_safe = jnp.where(isothermal, 1.0, L)
    T_ratio = jnp.where(isothermal, 1.0, T / Tb)
    p_power = pb * jnp.exp((-G0 / (R_AIR * L_safe)) * jnp.log(T_ratio))
    p_iso = pb * jnp.exp(-G0 * jnp.where(isothermal, dh, 0.0) / (R_AIR * Tb))
    p = jnp.where(isothermal, p_iso, p_power)
    rho = p / (R_AIR * T)
    a = jnp.sqrt(GAMMA * R_AIR * T)
    return Atmosphere(temperature=T, pressure=p, density=rho, speed_of_sound=a)


def density(altitude_m):
    """Air density, kg/m^3, of the standard atmosphere at geometric altitude (m), any
    shape (:func:`isa`'s density). (docs/model.md, equation 5.3)"""
    return isa(altitude_m).density
