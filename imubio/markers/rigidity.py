"""How rigid a marker cluster stays over a trial: the range of every pair's distance
(:func:`pair_distance_ranges`) and the per-frame misfit of a rigid fit (:func:`rigid_fit_rms`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError
from imubio.markers.clusters import cluster_reference, fit_cluster

__all__ = ["pair_distance_ranges", "rigid_fit_rms"]


def pair_distance_ranges(points_G: ArrayLike, labels=None):
    """Distance between every pair of markers over a trial: how rigid the cluster is.

    Parameters
    ----------
    points_G : array_like, shape (N, M, 3)
        Marker positions [m]; NaN = not seen (those frames are left out per pair).
    labels : sequence of str, length M, optional
        Marker names for the table (default ``"0"``, ``"1"``, ...).

    Returns
    -------
    pandas.DataFrame
        One row per pair (``a``, ``b``), columns ``median_m``, ``min_m``, ``max_m``,
        ``range_m`` (max − min), ``std_m`` and ``n_frames``. A rigid body has a range of
        a few times the marker noise; a shoe that bends, or skin, shows more.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.zeros((3, 3, 3))
    >>> pts[:, 1, 0] = [0.10, 0.10, 0.12]        # marker 1 moves away from marker 0
    >>> pts[:, 2, 1] = 0.05
    >>> pair_distance_ranges(pts, ["A", "B", "C"])[["a", "b", "range_m"]].round(3)
       a  b  range_m
    0  A  B    0.020
    1  A  C    0.000
    2  B  C    0.018
    """
    import pandas as pd  # for this table only: ~0.25 s CPU that `import imubio.markers` saves

    X = np.asarray(points_G, dtype=float)
    if X.ndim != 3 or X.shape[2] != 3 or X.shape[1] < 2:
        raise DegenerateInputError(f"points_G has shape {X.shape}; expected (N, M, 3) with M >= 2.")
    m = X.shape[1]
    labels = [str(i) for i in range(m)] if labels is None else [str(x) for x in labels]
    if len(labels) != m:
        raise DegenerateInputError(f"{len(labels)} labels for {m} markers; give one per marker.")
    rows = []
    for i in range(m):  # pairs, not samples
        for j in range(i + 1, m):
            d = np.linalg.norm(X[:, i] - X[:, j], axis=1)
            d = d[np.isfinite(d)]
            if d.size == 0:
                rows.append((labels[i], labels[j], np.nan, np.nan, np.nan, np.nan, np.nan, 0))
                continue
            rows.append((labels[i], labels[j], float(np.median(d)), float(d.min()),
                         float(d.max()), float(np.ptp(d)), float(d.std()), int(d.size)))
    return pd.DataFrame(rows, columns=["a", "b", "median_m", "min_m", "max_m", "range_m",
                                       "std_m", "n_frames"])


def rigid_fit_rms(points_G: ArrayLike, reference_M: ArrayLike | None = None) -> NDArray[np.float64]:
    """Per-frame RMS distance of the markers from a rigid fit of their cluster [m].

    The cluster is fitted frame by frame to ``reference_M`` (default: the trial's own
    :func:`cluster_reference`, i.e. the average shape) by :func:`fit_cluster`; its
    ``rms`` is returned. A rigid cluster stays at the marker noise; peaks show where it
    deforms (for a shoe: at push-off).

    Parameters
    ----------
    points_G : array_like, shape (N, M, 3), M >= 3
        Marker positions [m]; NaN = not seen.
    reference_M : array_like, shape (M, 3), optional
        The cluster's shape [m].

    Returns
    -------
    rms : ndarray, shape (N,)
        [m]; NaN in frames with fewer than 3 visible markers.

    Examples
    --------
    >>> import numpy as np
    >>> ref = np.array([[0.1, 0, 0], [0, 0.08, 0], [-0.1, 0, 0], [0, -0.05, 0.02]])
    >>> pts = np.repeat(ref[None], 4, axis=0)
    >>> pts[3, 0, 0] += 0.004                     # one marker 4 mm off in the last frame
    >>> np.round(rigid_fit_rms(pts, ref) * 1e3, 2)
    array([0.  , 0.  , 0.  , 1.73])
    """
    X = np.asarray(points_G, dtype=float)
    ref = cluster_reference(X) if reference_M is None else np.asarray(reference_M, dtype=float)
    return fit_cluster(X, ref).rms
