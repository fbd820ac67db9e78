"""Time derivatives by central differences, second-order accurate to the ends."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError
from imubio.signals.sampling import _check_fs

__all__ = ["derivative"]


def derivative(x: ArrayLike, fs: float, order: int = 1) -> NDArray[np.float64]:
    """Time derivative by central differences along axis 0.

    First derivative: ``(x[k+1] - x[k-1]) * fs / 2`` inside, second-order
    one-sided differences at the two ends (``numpy.gradient`` with
    ``edge_order=2``). Second derivative (``order=2``):
    ``(x[k+1] - 2 x[k] + x[k-1]) * fs**2`` inside, the four-point one-sided
    stencil ``2x0 - 5x1 + 4x2 - x3`` at the ends. Both are second-order
    accurate everywhere. A NaN sample makes NaN of the outputs whose stencil
    touches it, nothing more. Differentiation amplifies noise: low-pass first.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal sampled at ``fs`` (unit U).
    fs : float
        Sampling rate [Hz].
    order : {1, 2}, default 1
        Which derivative.

    Returns
    -------
    dx : ndarray, shape (N, ...)
        Derivative [U/s] or [U/s²].

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(5) / 10.0
    >>> derivative(t**2, fs=10.0)
    array([0. , 0.2, 0.4, 0.6, 0.8])
    >>> derivative(t**2, fs=10.0, order=2)
    array([2., 2., 2., 2., 2.])
    """
    fs = _check_fs(fs)
    x = np.asarray(x, dtype=float)
    if order == 1:
        if x.shape[0] < 3:
            raise DegenerateInputError(
                f"x has {x.shape[0]} samples; a derivative needs at least 3."
            )
        return np.gradient(x, 1.0 / fs, axis=0, edge_order=2)
    if order == 2:
        if x.shape[0] < 4:
            raise DegenerateInputError(
                f"x has {x.shape[0]} samples; a second derivative needs at least 4."
            )
        out = np.empty_like(x)
        out[1:-1] = x[2:] - 2.0 * x[1:-1] + x[:-2]
        out[0] = 2.0 * x[0] - 5.0 * x[1] + 4.0 * x[2] - x[3]
        out[-1] = 2.0 * x[-1] - 5.0 * x[-2] + 4.0 * x[-3] - x[-4]
        return out * fs**2
    raise DegenerateInputError(f"order = {order!r}; expected 1 or 2.")
