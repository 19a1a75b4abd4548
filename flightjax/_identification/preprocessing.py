"""Preprocessing of flight data for identification: smoothing and differentiation.

Savitzky-Golay filters (local least-squares polynomials, quadratic) over a window of
``2 half + 1`` samples: the smoothed signal and its first derivative. Used by equation
error, whose regressors and targets (accelerations) come from noisy measured states.
"""

from __future__ import annotations

import numpy as np

__all__ = ["savgol_derivative", "savgol_smooth"]


def _window_filter(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Apply the centred window `w` (2 h + 1 weights) along axis 0; the first and last
    h samples are NaN (callers drop them)."""
    half = (len(w) - 1) // 2
    n = y.shape[0]
    out = np.full(y.shape, np.nan)
    acc = np.zeros((n - 2 * half,) + y.shape[1:])
    for j, wj in enumerate(w):
        acc += wj * y[j:n - 2 * half + j]
    out[half:n - half] = acc
    return out


def savgol_derivative(y: np.ndarray, dt: float, half: int) -> np.ndarray:
    """Smoothed first derivative along axis 0 (local linear fit over 2 half + 1 samples)."""
    k = np.arange(-half, half + 1, dtype=float)
    return _window_filter(y, k / (dt * np.sum(k * k)))


def savgol_smooth(y: np.ndarray, half: int) -> np.ndarray:
    """Local quadratic least-squares smoothing along axis 0 over 2 half + 1 samples (the
    Savitzky-Golay filter)."""
    k = np.arange(-half, half + 1, dtype=float)
    m = 2 * half + 1
    s2, s4 = np.sum(k**2), np.sum(k**4)
    return _window_filter(y, (s4 - s2 * k**2) / (m * s4 - s2**2))


