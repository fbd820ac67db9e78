"""Reductions of time-first arrays with a few columns, ``(N, 3)`` or ``(N, 4)``, column by column.

numpy reduces an ``(N, 3)`` array along either axis through an inner loop of length 3:
about a hundred times slower than reducing each column on its own (8571 × 3: ``x.sum(axis=0)``
330 µs, one column 4 µs). In the motion chain such reductions took about a third of its time.
Row-wise results here are the same numbers as numpy's (the same additions in the same order);
column sums are numpy's pairwise sum of each column, which differ from ``x.sum(axis=0)`` by
rounding only.
"""

from __future__ import annotations

import numpy as np


def rows_finite(*arrays: np.ndarray) -> np.ndarray:
    """Rows where every column of every ``(N, k)`` array is finite, shape (N,)."""
    ok = np.isfinite(arrays[0][:, 0])
    for x in arrays:
        for j in range(x.shape[1]):
            ok &= np.isfinite(x[:, j])
    return ok


def row_squares(x: np.ndarray) -> np.ndarray:
    """Sum of squares of each row of an ``(N, k)`` array, shape (N,): ``np.sum(x**2, axis=1)``."""
    out = x[:, 0] * x[:, 0]
    for j in range(1, x.shape[1]):
        out += x[:, j] * x[:, j]
    return out


def row_norms(x: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row, shape (N,): ``np.linalg.norm(x, axis=1)``."""
    return np.sqrt(row_squares(x))


def column_sums(x: np.ndarray) -> np.ndarray:
    """Sum of each column of an ``(N, k)`` array, shape (k,)."""
    return np.array([x[:, j].sum() for j in range(x.shape[1])])


def column_means(x: np.ndarray) -> np.ndarray:
    """Mean of each column of an ``(N, k)`` array, shape (k,)."""
    return column_sums(x) / x.shape[0]


def row_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of each row of two ``(N, 3)`` arrays: ``np.cross(a, b)``, the same
    products and differences (np.cross moves axes and allocates; ~10x slower on (N, 3))."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def select_rows(x: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``x[keep]`` for a boolean ``keep`` of shape (N,): the same rows in the same order. A
    view when they are one run (the usual case: every row but a few at the ends), which
    boolean indexing of an (N, 3) array copies at ~50x the cost."""
    idx = np.flatnonzero(keep)
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        return x[idx[0]:idx[-1] + 1]
    return np.compress(keep, x, axis=0)
