"""Long traces drawn as all their samples draw them, from a few (M4 decimation), and the
shading of samples where a sensor sat at its rail."""

from __future__ import annotations

import warnings

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["decimated", "trace", "shade_saturated"]


def decimated(x: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray:
    """Indices of the samples of a line (x, y) that draw it as all of them do, at ``columns``
    bins across its x range: each bin's first, last, lowest and highest sample (M4; Jugel et
    al. 2014, "M4: a visualization-oriented time series data aggregation"), and every
    non-finite sample with its neighbours, so a gap in the line stays where it was.

    For drawing only: metrics are never computed on decimated data. With ``columns`` several
    times the axes' width in pixels, no pixel column loses its extremes or its end points.

    Parameters
    ----------
    x : ndarray, shape (N,) — increasing (e.g. time [s])
    y : ndarray, shape (N,) — the values drawn
    columns : int — bins across x (a line of at most 4 samples a bin is returned whole)

    Returns
    -------
    ndarray of int, shape (M,) — increasing indices into x and y, M ≤ N

    Examples
    --------
    >>> t = np.linspace(0, 1, 100_001)
    >>> keep = decimated(t, np.sin(40 * t), columns=1000)
    >>> len(keep) <= 4000, int(keep[0]), int(keep[-1])
    (True, 0, 100000)
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    if n <= 4 * columns or columns < 1:
        return np.arange(n)
    bins = np.minimum(((x - x[0]) / (x[-1] - x[0]) * columns).astype(np.int64), columns - 1)
    starts = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])
    stops = np.r_[starts[1:], n]
    finite = np.isfinite(y)
    filled = np.where(finite, y, np.nan)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a bin of NaN only: no extreme
        low = np.fmin.reduceat(filled, starts)
        high = np.fmax.reduceat(filled, starts)
    of_bin = np.repeat(np.arange(len(starts)), stops - starts)
    at_low = np.flatnonzero(filled == low[of_bin])
    at_high = np.flatnonzero(filled == high[of_bin])
    first_low = at_low[np.r_[True, of_bin[at_low][1:] != of_bin[at_low][:-1]]]
    first_high = at_high[np.r_[True, of_bin[at_high][1:] != of_bin[at_high][:-1]]]
    gaps = np.flatnonzero(~finite)
    keep = np.concatenate([starts, stops - 1, first_low, first_high, gaps,
                           np.clip(gaps - 1, 0, n - 1), np.clip(gaps + 1, 0, n - 1)])
    return np.unique(keep)


def trace(ax, x, y, *args, **kwargs):
    """``ax.plot(x, y, …)`` of a long trace, decimated for drawing (:func:`decimated`) at four
    bins a pixel column of the figure's width as saved."""
    fig = ax.get_figure()
    dpi = plt.rcParams["savefig.dpi"]
    columns = 4 * int(np.ceil(fig.get_figwidth() * (fig.dpi if dpi == "figure" else dpi)))
    keep = decimated(x, y, columns)
    return ax.plot(np.asarray(x)[keep], np.asarray(y)[keep], *args, **kwargs)


def shade_saturated(ax, time, saturated):
    if np.any(saturated):
        ax.fill_between(time, 0, 1, where=saturated, transform=ax.get_xaxis_transform(),
                        color="#f6d7a7", lw=0, label="gyro saturated")
