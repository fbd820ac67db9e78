"""What every part of :mod:`imubio.signals` shares: the sampling-rate check, and the runs of
True in a mask (the one place the suite finds stretches: gaps, rests, clipped runs).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError

__all__ = ["true_runs"]


def _check_fs(fs: float) -> float:
    fs = float(fs)
    if not np.isfinite(fs) or fs <= 0:
        raise DegenerateInputError(f"sampling rate fs = {fs!r} Hz; expected a positive number.")
    return fs


def true_runs(mask: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Start and stop (exclusive) indices of each run of True in a 1-D boolean mask.

    The one place the suite finds stretches: gaps, rests, clipped runs, gap-free runs.

    Examples
    --------
    >>> starts, stops = true_runs([0, 1, 1, 0, 1])
    >>> starts.tolist(), stops.tolist()
    ([1, 4], [3, 5])
    """
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=bool).astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
