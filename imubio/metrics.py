"""Agreement metrics between two measurements of the same quantity.

Every function pairs samples element by element and ignores a pair where
either value is NaN (a missing marker frame, a saturated gyro sample set to
NaN). Reductions run along ``axis`` (default 0, time), so ``(N, 3)`` inputs
give one value per axis. An empty result (no valid pair in some slice) raises
:class:`~imubio.errors.DegenerateInputError` rather than returning NaN.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError

__all__ = ["rmse", "pearson_r", "bland_altman"]


def _paired(a: ArrayLike, b: ArrayLike, axis: int | None, need: int):
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise DegenerateInputError(
            f"a has shape {a.shape} and b {b.shape}; expected the same shape "
            "(resample one onto the other's time stamps first)."
        )
    ok = np.isfinite(a) & np.isfinite(b)
    n = ok.sum(axis=axis)
    if a.size == 0 or np.any(n < need):
        raise DegenerateInputError(
            f"fewer than {need} sample pairs with both values finite (counts {np.ravel(n).tolist()[:6]}"
            f"{'…' if np.size(n) > 6 else ''}) along axis {axis}; nothing to compare."
        )
    return np.where(ok, a, 0.0), np.where(ok, b, 0.0), ok, n


def rmse(a: ArrayLike, b: ArrayLike, axis: int | None = 0) -> NDArray[np.float64] | float:
    """Root-mean-square difference ``sqrt(mean((a - b)**2))`` over valid pairs.

    Parameters
    ----------
    a, b : array_like, same shape, e.g. (N, 3)
        Two measurements of one quantity (unit U); NaN = missing.
    axis : int or None, default 0
        Axis to reduce (None: all elements).

    Returns
    -------
    rmse : ndarray or float
        [U]; the shape of ``a`` without ``axis``.

    Examples
    --------
    >>> import numpy as np
    >>> rmse([1.0, 2.0, np.nan, 4.0], [1.0, 4.0, 3.0, 4.0])
    np.float64(1.1547005383792515)
    """
    a, b, ok, n = _paired(a, b, axis, 1)
    return np.sqrt(np.sum((a - b) ** 2, axis=axis) / n)


def pearson_r(a: ArrayLike, b: ArrayLike, axis: int | None = 0) -> NDArray[np.float64] | float:
    """Pearson correlation coefficient over valid pairs.

    Parameters
    ----------
    a, b : array_like, same shape
        Two measurements; NaN = missing.
    axis : int or None, default 0
        Axis to reduce.

    Returns
    -------
    r : ndarray or float
        In [-1, 1], dimensionless.

    Raises
    ------
    DegenerateInputError
        Fewer than 2 valid pairs, or zero variance in a slice.

    Examples
    --------
    >>> import numpy as np
    >>> float(pearson_r([0.0, 1.0, 2.0, np.nan], [1.0, 3.0, 5.0, 0.0]))
    1.0
    """
    a, b, ok, n = _paired(a, b, axis, 2)
    ma = np.sum(a, axis=axis, keepdims=True) / np.sum(ok, axis=axis, keepdims=True)
    mb = np.sum(b, axis=axis, keepdims=True) / np.sum(ok, axis=axis, keepdims=True)
    da = np.where(ok, a - ma, 0.0)
    db = np.where(ok, b - mb, 0.0)
    saa = np.sum(da * da, axis=axis)
    sbb = np.sum(db * db, axis=axis)
    if np.any(saa == 0) or np.any(sbb == 0):
        raise DegenerateInputError(
            "one input is constant over the valid samples; the correlation is undefined."
        )
    return np.clip(np.sum(da * db, axis=axis) / np.sqrt(saa * sbb), -1.0, 1.0)


def bland_altman(
    a: ArrayLike, b: ArrayLike, axis: int | None = 0, *, k: float = 1.96
) -> tuple[NDArray[np.float64] | float, NDArray[np.float64] | float, NDArray[np.float64] | float]:
    """Bland–Altman bias and limits of agreement of ``a - b``.

    ``bias = mean(a - b)``, limits ``bias ± k · sd(a - b)`` (sample standard
    deviation, ddof = 1), over valid pairs.

    Parameters
    ----------
    a, b : array_like, same shape
        Two measurements (unit U); NaN = missing.
    axis : int or None, default 0
        Axis to reduce.
    k : float, default 1.96
        Width of the limits in standard deviations (1.96: 95 % for normal
        differences).

    Returns
    -------
    bias, lower, upper : ndarray or float
        [U].

    Examples
    --------
    >>> import numpy as np
    >>> bias, lo, hi = bland_altman([1.0, 2.0, 3.0, np.nan], [0.9, 2.1, 2.7, 5.0])
    >>> print(f"{bias:.3f} {lo:.3f} {hi:.3f}")
    0.100 -0.292 0.492
    """
    a, b, ok, n = _paired(a, b, axis, 2)
    d = a - b
    bias = np.sum(d, axis=axis) / n
    dev = np.where(ok, d - (np.expand_dims(bias, axis) if axis is not None else bias), 0.0)
    sd = np.sqrt(np.sum(dev**2, axis=axis) / (n - 1))
    return bias, bias - k * sd, bias + k * sd
