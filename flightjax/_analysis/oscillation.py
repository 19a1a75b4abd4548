"""Dynamic modes from time responses: fit a damped sinusoid (e.g. the phugoid).

Used to compare a mode of flightjax's model (or its linearisation) with the same mode in a
reference (JSBSim) recording. Plain numpy, outside ``jit``.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import numpy as np

from .._io.flight_data import FlightData
from .._validation import InputError

__all__ = ["DampedOscillation", "fit_damped_oscillation", "phugoid_fit"]

_MAX_POINTS = 2000  # the fit needs a few points per cycle, not every sample


def _residual(tt, y, sigma, omega):
    env = np.exp(-sigma * tt)
    basis = np.stack([np.ones_like(tt), tt, env * np.cos(omega * tt), env * np.sin(omega * tt)],
                     axis=1)
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    r = y - basis @ coef
    return float(r @ r), coef


class DampedOscillation(eqx.Module):
    """A fitted ``y(t) = offset + trend (t - t0) + amplitude exp(-sigma (t - t0))
    cos(omega (t - t0) + phase)`` (:func:`fit_damped_oscillation`).

    - `period_s`: s, the damped period ``2 pi / omega``.
    - `damping_ratio`: ``sigma / sqrt(sigma^2 + omega^2)`` (negative: growing).
    - `omega_rad_s`: rad/s; `sigma_1_s`: 1/s; `natural_frequency_rad_s`: rad/s.
    - `amplitude`, `offset` (units of ``y``), `trend` (units of ``y`` per s).
    - `rms_residual`: RMS of the fit's residual; `n_crossings`: zero crossings used.
    - `channel`: what was fitted (:func:`phugoid_fit`), or ``""``.

    Also reads like the previous release's dict (``fit["period_s"]``).
    """

    period_s: float
    damping_ratio: float
    omega_rad_s: float
    sigma_1_s: float
    natural_frequency_rad_s: float
    amplitude: float
    offset: float
    trend: float
    rms_residual: float
    n_crossings: int
    channel: str = eqx.field(static=True, default="")

    def __getitem__(self, key: str):
        if key not in self.__dataclass_fields__:
            raise KeyError(key)
        return getattr(self, key)


def fit_damped_oscillation(t, y) -> DampedOscillation:
    """Fit ``y(t) = c0 + c1 (t - t0) + A exp(-sigma (t - t0)) cos(omega (t - t0) + phase)``.

    The frequency is first estimated from the zero crossings of the linearly detrended
    signal, then ``(sigma, omega)`` are refined by a zooming grid search on the least-squares
    residual with the linear coefficients solved exactly (variable projection).

    **Arguments:**

    - `t`: ``(n,)`` s, increasing.
    - `y`: ``(n,)`` the response (any unit), covering at least about 1.5 cycles.

    **Returns:** a :class:`DampedOscillation`.

    **Raises:** :class:`flightjax.InputError` if the signal has fewer than 3 zero crossings
    about its trend.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.ndim != 1 or t.shape != y.shape or t.size < 8:
        raise InputError(f"t, y: expected equal shapes (n,) with n >= 8, got {t.shape}, "
                         f"{y.shape}")
    if not (np.isfinite(t).all() and np.isfinite(y).all()) or (np.diff(t) <= 0).any():
        raise InputError("t, y: must be finite, with t strictly increasing")
    stride = max(1, t.size // _MAX_POINTS)
    tt, y = t[::stride] - t[0], y[::stride]
    detrended = y - np.polyval(np.polyfit(tt, y, 1), tt)
    s = np.signbit(detrended)
    k = np.nonzero(s[1:] != s[:-1])[0]
    # linear interpolation of each crossing
    crossings = tt[k] - detrended[k] * (tt[k + 1] - tt[k]) / (detrended[k + 1] - detrended[k])
    if crossings.size < 3:
        raise InputError(f"y: only {crossings.size} zero crossing(s) about the trend; record "
                         f"longer (at least 1.5 cycles) to fit an oscillation")
    omega0 = math.pi / float(np.median(np.diff(crossings)))
    w_lo, w_hi, s_lo, s_hi = 0.6 * omega0, 1.4 * omega0, -0.3 * omega0, 0.3 * omega0
    best = (math.inf, omega0, 0.0, None)
    for _ in range(6):
        for omega in np.linspace(w_lo, w_hi, 17):
            for sigma in np.linspace(s_lo, s_hi, 17):
                r, coef = _residual(tt, y, sigma, omega)
                if r < best[0]:
                    best = (r, omega, sigma, coef)
        _, omega, sigma, _ = best
        dw, ds = (w_hi - w_lo) / 8, (s_hi - s_lo) / 8
        w_lo, w_hi, s_lo, s_hi = omega - dw, omega + dw, sigma - ds, sigma + ds
    r, omega, sigma, coef = best
    omega, sigma = float(omega), float(sigma)
    wn = math.hypot(sigma, omega)
    return DampedOscillation(
        period_s=2 * math.pi / omega, damping_ratio=sigma / wn, omega_rad_s=omega,
        sigma_1_s=sigma, natural_frequency_rad_s=wn,
        amplitude=float(math.hypot(coef[2], coef[3])), offset=float(coef[0]),
        trend=float(coef[1]), rms_residual=math.sqrt(r / tt.size),
        n_crossings=int(crossings.size))


def phugoid_fit(data: FlightData, channel: str = "airspeed", t_start=None,
                t_end=None) -> DampedOscillation:
    """Fit the phugoid (a damped sinusoid) to one channel of a recorded response.

    **Arguments:**

    - `data`: a :class:`flightjax.FlightData`, e.g. after a short elevator pulse.
    - `channel`: ``"airspeed"`` (the measured one, else derived from `v_w`, `q_wb`),
      ``"pitch"`` (from `q_wb`) or ``"altitude"`` (from `p_w`).
    - `t_start`, `t_end`: the window, s (start it after the short-period transient).

    **Returns:** the :class:`DampedOscillation` of :func:`fit_damped_oscillation`, with
    its `channel`.
    """
    if channel not in ("airspeed", "pitch", "altitude"):
        raise InputError(f"channel: must be 'airspeed', 'pitch' or 'altitude', got {channel!r}")
    data = data.crop(t_start, t_end)
    if channel == "airspeed":
        y = data.airspeed if data.airspeed is not None else data.air_data()[0]
    elif channel == "pitch":
        y = data.euler()[:, 1]
    else:
        y = data.altitude()
    out = fit_damped_oscillation(np.asarray(data.t), np.asarray(y, dtype=np.float64))
    return dataclasses.replace(out, channel=channel)
