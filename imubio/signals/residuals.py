"""Winter's residual analysis: a low-pass cut-off chosen from the data
(:func:`residual_analysis`), its residuals from the spectrum and the filter's exact gain.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.fft import dst

from imubio.errors import DegenerateInputError
from imubio.signals.filters import _butter_sos, _check_length, _padlen
from imubio.signals.sampling import _check_fs, true_runs

__all__ = ["residual_analysis"]


def _stop_gain_squared(scale: NDArray, tan_f: NDArray, order: int) -> NDArray:
    """``(1 − G)²`` of the two-pass bilinear Butterworth, shape (C, M), for C cut-offs given as
    ``scale = 1 / tan(pi f_design / fs)`` and M frequencies as ``tan_f = tan(pi f / fs)``:
    ``1 − G = 1 / (1 + (tan(pi f_design/fs) / tan(pi f/fs))^(2 order))``.

    In place on one (C, M) array (a trial's C × M is about 2.7 MB; temporaries cost more
    than the arithmetic), the power by repeated products (``**`` calls ``pow`` per element).
    """
    inv = np.multiply.outer(scale, tan_f)
    np.multiply(inv, inv, out=inv)
    np.reciprocal(inv, out=inv)  # (tan fd / tan f)^2
    out = inv.copy() if order > 1 else inv
    for _ in range(order - 1):
        out *= inv
    out += 1.0
    np.reciprocal(out, out=out)
    np.multiply(out, out, out=out)
    return out


def _residual_squares(x: NDArray, fs: float, grid: NDArray, order: int, min_run: int
                      ) -> tuple[NDArray, int]:
    """Sum of squares of ``x − lowpass(x, fs, fc, order)`` for every ``fc`` of ``grid``, from
    the spectrum, and the number of samples summed (``x``: shape (N, K), NaN = missing).

    Each gap-free stretch longer than ``min_run`` samples (the filter's edge padding, as
    :func:`lowpass_runs` skips shorter ones) of each column counts. The stretch is extended
    oddly about both of its end samples, as ``sosfiltfilt`` extends it at each edge, but
    without end: minus the line through its end samples, that is a sine series (DST-I),
    and the zero-phase filter multiplies each of its terms by its gain ``G(f) = |H(f)|²``
    (a line passes unchanged). So the residual's sum of squares is
    ``Σ_k (1 − G(f_k))² D_k²`` over the sine coefficients ``D_k``: one transform for every
    cut-off, instead of one filtering per cut-off. It differs from the filtered residual
    only near the stretch's ends, where ``sosfiltfilt`` pads a few samples instead.
    """
    c = (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))  # lowpass's two-pass correction (_design)
    scale = c / np.tan(np.pi * grid / fs)  # 1 / tan(pi f_design / fs) for each cut-off
    squares, count = np.zeros(grid.size), 0
    finite = np.isfinite(x)
    groups: dict[bytes, list[int]] = {}  # columns with the same gaps transformed together
    for j in range(x.shape[1]):
        groups.setdefault(np.packbits(finite[:, j]).tobytes(), []).append(j)
    for cols in groups.values():
        for start, stop in zip(*true_runs(finite[:, cols[0]]), strict=True):
            n = stop - start
            if n <= min_run:
                continue
            run = x[start:stop, cols]
            line = run[:1] + (run[-1:] - run[:1]) * (np.arange(n) / (n - 1))[:, None]
            power = (dst(run[1:-1] - line[1:-1], type=1, axis=0, norm="ortho") ** 2).sum(axis=1)
            f = np.arange(1, n - 1) * (fs / (2.0 * (n - 1)))  # the sine terms' frequencies [Hz]
            squares += (_stop_gain_squared(scale, np.tan(np.pi * f / fs), order) * power).sum(axis=1)
            count += n * len(cols)
    return squares, count


def residual_analysis(
    x: ArrayLike,
    fs: float,
    cutoffs: ArrayLike | None = None,
    *,
    order: int = 2,
    noise_from_hz: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Winter's residual analysis: pick a low-pass cut-off from the data.

    For each trial cut-off ``fc`` the residual is
    ``rms(x - lowpass(x, fs, fc))`` over all samples and channels (pooled: one
    cut-off for the whole array; call per channel for one each). At high
    ``fc`` the residual is almost pure noise and falls linearly with ``fc``; a
    straight line fitted there (cut-offs >= ``noise_from_hz``) is extended to
    ``fc = 0``, its intercept estimating the noise rms. The chosen cut-off is
    the lowest ``fc`` at which the residual curve comes down to that
    intercept (linear interpolation between grid points): the residual there is
    all noise and no signal.

    The residuals come from the signal's spectrum, not from filtering once per cut-off:
    the zero-phase filter's gain ``G(f)`` is known exactly, so the residual of each
    cut-off is the power the filter removes, ``Σ (1 − G(f))² |X(f)|²``, over the sine
    series of each stretch extended oddly about its end samples (one transform for the
    whole grid). That is :func:`lowpass`'s residual but for its edge padding: on the
    suite's data the residuals agree to 1e-6–7e-3 relative and the chosen cut-off to
    0.01 Hz (``tests/test_signals.py`` checks it against the filtered residual on the
    twin, the shipped real recordings and the motion benchmark's windows).

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal (e.g. marker coordinates [m]). NaN marks missing samples: each gap-free
        stretch is filtered on its own (:func:`lowpass_runs`) and the residual is pooled
        over every stretch long enough to filter, so dropouts shorten the data but do
        not choose which part of it sets the cut-off.
    fs : float
        Sampling rate [Hz].
    cutoffs : array_like, shape (C,), optional
        Increasing trial cut-offs [Hz] below ``fs / 2``. Default: 0.5 Hz steps
        from 0.5 Hz to 0.45 fs.
    order : int, default 2
        Single-pass Butterworth order, as :func:`lowpass` (with its two-pass
        cut-off convention).
    noise_from_hz : float, optional
        Lower edge of the noise band used for the line fit [Hz]. Default: the
        upper half of the cut-off grid (``cutoffs >= median(cutoffs)``).

    Returns
    -------
    cutoffs : ndarray, shape (C,)
        The grid [Hz].
    residuals : ndarray, shape (C,)
        Residual rms at each cut-off [unit of x].
    chosen_cutoff : float
        The selected cut-off [Hz].

    Raises
    ------
    DegenerateInputError
        If fewer than 3 grid points lie in the noise band, or the residual
        curve never reaches the noise intercept.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> fs = 100.0
    >>> t = np.arange(1000) / fs
    >>> x = np.sin(2 * np.pi * 1.0 * t) + 0.002 * rng.standard_normal(t.size)
    >>> grid, res, fc = residual_analysis(x, fs, np.arange(1.0, 45.0, 1.0))
    >>> bool(1.0 < fc < 10.0)
    True
    """
    fs = _check_fs(fs)
    x = np.asarray(x, dtype=float)
    if cutoffs is None:
        cutoffs = np.arange(0.5, 0.45 * fs, 0.5)
    grid = np.asarray(cutoffs, dtype=float)
    if grid.ndim != 1 or grid.size < 4 or not (np.diff(grid) > 0).all():
        raise DegenerateInputError(
            f"cutoffs has shape {grid.shape}; expected at least 4 increasing frequencies [Hz]."
        )
    for fc in (grid[0], grid[-1]):  # the grid inside (0, fs/2) and the order valid, as lowpass checks
        sos = _butter_sos(fs, fc, order, True)[0]
    if np.isfinite(x).all():
        _check_length(x, sos)  # as lowpass: too short for the filter's edge padding
    squares, count = _residual_squares(x.reshape(len(x), -1), fs, grid, order, _padlen(sos))
    if count == 0:
        raise DegenerateInputError("x has no gap-free stretch long enough to filter; nothing "
                                   "to choose a cut-off from")
    res = np.sqrt(squares / count)
    lo = float(np.median(grid)) if noise_from_hz is None else float(noise_from_hz)
    band = grid >= lo
    if band.sum() < 3:
        raise DegenerateInputError(
            f"only {int(band.sum())} cut-offs at or above {lo} Hz for the noise line; "
            "give a grid reaching closer to fs/2 or lower noise_from_hz."
        )
    slope, intercept = np.polyfit(grid[band], res[band], 1)
    below = np.flatnonzero(res <= intercept)
    if below.size == 0 or below[0] == 0:
        if below.size and below[0] == 0:
            return grid, res, float(grid[0])
        raise DegenerateInputError(
            "the residual never comes down to the noise line's intercept; the grid may not "
            "reach the noise band, or the signal has no noise-dominated band."
        )
    i = below[0]
    f0, f1, r0, r1 = grid[i - 1], grid[i], res[i - 1], res[i]
    fc = f0 + (r0 - intercept) * (f1 - f0) / (r0 - r1)
    return grid, res, float(fc)
