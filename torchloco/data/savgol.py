"""Savitzky-Golay smoothing in numpy (a local least-squares polynomial fit; no scipy).

The released CMS code smooths the unshifted latent columns with window 41, order 3. Interior points
use the fixed convolution weights of the centred fit; the first and last ``window // 2`` points are
the values of a polynomial fitted to the first / last full window (scipy's ``mode="interp"``).
"""

from __future__ import annotations

import numpy as np


def _check(window: int, order: int) -> None:
    if window < 1 or window % 2 == 0:
        raise ValueError(f"savgol window must be a positive odd number of samples, got {window}")
    if not 0 <= order < window:
        raise ValueError(f"savgol order must be in [0, window), got order {order} for window {window}")


def savgol_coeffs(window: int, order: int) -> np.ndarray:
    """Weights ``c`` of the centred fit: ``y[i] = sum_k c[k] x[i - window//2 + k]``."""
    _check(window, order)
    half = window // 2
    a = np.vander(np.arange(-half, half + 1, dtype=np.float64), order + 1, increasing=True)  # [window, order+1]
    return np.linalg.pinv(a)[0]  # value of the fitted polynomial at offset 0


def savgol_filter(x: np.ndarray, window: int = 41, order: int = 3) -> np.ndarray:
    """Smooth ``x`` (``[T]`` or ``[T, C]``) along axis 0.

    A series shorter than ``window`` is fitted with the largest odd window that fits (and an order
    below it); a series of fewer than ``order + 2`` samples is returned unchanged.
    """
    _check(window, order)
    x = np.asarray(x, dtype=np.float64)
    squeeze = x.ndim == 1
    x2 = x[:, None] if squeeze else x.reshape(x.shape[0], -1)
    n = x2.shape[0]
    if n < window:
        window = n if n % 2 else n - 1
        order = min(order, window - 1)
        if window < order + 2 or window < 3:
            return x.copy()
    half = window // 2
    c = savgol_coeffs(window, order)
    out = np.empty_like(x2)
    # interior: correlation with c
    windows = np.lib.stride_tricks.sliding_window_view(x2, window, axis=0)  # [n-window+1, C, window]
    out[half : n - half] = windows @ c
    # edges: evaluate the polynomial fitted to the first / last window
    t = np.arange(window, dtype=np.float64)
    a = np.vander(t, order + 1, increasing=True)
    pinv = np.linalg.pinv(a)  # [order+1, window]
    for sl_fit, idx in ((slice(0, window), np.arange(half)), (slice(n - window, n), np.arange(window - half, window))):
        coef = pinv @ x2[sl_fit]  # [order+1, C]
        out[idx + sl_fit.start] = a[idx] @ coef
    return out[:, 0] if squeeze else out.reshape(x.shape)
