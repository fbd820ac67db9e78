"""A technical marker cluster: its reference shape and its frame-by-frame rigid fit.

:func:`cluster_reference` takes the cluster's shape from a static stretch (its frame M: the
principal axes, origin at the centroid); :func:`fit_cluster` fits that shape to every frame
(Söderkvist & Wedin 1993, the SVD of the paper's eq. 2–5), giving ``R_G_M`` and ``p_G_M``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateGeometryWarning, DegenerateInputError
from imubio.rotations import proper_rotation_svd

__all__ = ["ClusterFit", "fit_cluster", "cluster_reference"]


@dataclass(frozen=True)
class ClusterFit:
    """Frame-by-frame rigid fit of a marker cluster (see :func:`fit_cluster`).

    Attributes
    ----------
    R_G_M : ndarray, shape (N, 3, 3)
        Orientation of the cluster frame M in G (``v_G = R_G_M @ v_M``); NaN
        in frames that cannot be fitted.
    p_G_M : ndarray, shape (N, 3)
        Origin of M in G [m]; NaN likewise.
    rms : ndarray, shape (N,)
        Root-mean-square distance between the visible markers and the fitted
        reference [m]; NaN likewise.
    n_visible : ndarray of int, shape (N,)
        Number of markers used in each frame.
    collinear : ndarray of bool, shape (N,)
        Frames with at least 3 visible markers that were nevertheless left
        NaN because those markers are (nearly) collinear in the reference, so
        the rotation about their line is undetermined.
    """

    R_G_M: NDArray[np.float64]
    p_G_M: NDArray[np.float64]
    rms: NDArray[np.float64]
    n_visible: NDArray[np.int64]
    collinear: NDArray[np.bool_]


def fit_cluster(
    points_G: ArrayLike, reference_M: ArrayLike, *, collinear_tol: float = 1e-3
) -> ClusterFit:
    """Least-squares rigid fit of a marker cluster to its reference, frame by frame.

    For each frame, finds the rotation ``R_G_M`` and origin ``p_G_M`` that
    minimise ``Σ_i |points_G[i] - (R_G_M @ reference_M[i] + p_G_M)|²`` over
    the visible markers (Söderkvist & Wedin 1993; Challis 1995; the same
    SVD construction as the paper's eq. 2–5): with centred coordinates and
    the cross-dispersion ``C = Σ x_i r_i^T = U W V^T``,
    ``R = U diag(1, 1, det(U V^T)) V^T``, which is always a proper rotation
    (the det correction handles planar clusters and noisy or mirrored data
    that would otherwise give a reflection). Vectorised: one batched SVD over
    all frames with a visibility mask per frame.

    Frames with fewer than 3 visible markers give NaN. Frames whose visible
    markers are collinear in the reference (second principal spread below
    ``collinear_tol`` times the first) also give NaN, are flagged in
    ``collinear`` and raise one :class:`DegenerateGeometryWarning`.

    Parameters
    ----------
    points_G : array_like, shape (N, M, 3)
        Measured marker positions in G [m]; NaN = not visible.
    reference_M : array_like, shape (M, 3)
        The same markers in the cluster frame M [m] (e.g. from
        :func:`cluster_reference`); NaN rows are treated as never visible.
    collinear_tol : float, default 1e-3
        Relative threshold of the collinearity test (ratio of the second to
        the first singular value of the centred visible reference markers).

    Returns
    -------
    ClusterFit
        ``R_G_M`` (N, 3, 3), ``p_G_M`` (N, 3) [m], ``rms`` (N,) [m],
        ``n_visible`` (N,), ``collinear`` (N,).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> ref = np.array([[0.05, 0, 0], [0, 0.05, 0], [-0.05, 0, 0], [0, -0.04, 0.02]])
    >>> R_true = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    >>> pts = (ref @ R_true.T + [0.1, 0.2, 0.9])[None]
    >>> pts[0, 3] = np.nan                      # one marker hidden: 3 still visible
    >>> fit = fit_cluster(pts, ref)
    >>> bool(np.allclose(fit.R_G_M[0], R_true)), np.round(fit.p_G_M[0], 6), fit.n_visible
    (True, array([0.1, 0.2, 0.9]), array([3]))
    """
    X = np.asarray(points_G, dtype=float)
    ref = np.asarray(reference_M, dtype=float)
    if X.ndim != 3 or X.shape[2] != 3:
        raise DegenerateInputError(f"points_G has shape {X.shape}; expected (N, M, 3).")
    if ref.shape != X.shape[1:]:
        raise DegenerateInputError(
            f"reference_M has shape {ref.shape}; expected {X.shape[1:]} (one row per "
            "marker of points_G, same order)."
        )
    n = X.shape[0]
    vis = np.isfinite(X).all(axis=2) & np.isfinite(ref).all(axis=1)[None, :]
    w = vis.astype(float)
    nv = vis.sum(axis=1)
    Xz = np.where(vis[..., None], X, 0.0)
    Rz = np.where(vis[..., None], ref[None], 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        cx = Xz.sum(axis=1) / nv[:, None]
        cr = Rz.sum(axis=1) / nv[:, None]
    enough = nv >= 3
    cx[~enough] = 0.0
    cr[~enough] = 0.0
    Xc = (Xz - cx[:, None]) * w[..., None]
    Rc = (Rz - cr[:, None]) * w[..., None]
    # reference geometry of the visible subset: collinear -> rotation undetermined
    sref = np.linalg.svd(Rc, compute_uv=False)  # (N, 3), descending
    with np.errstate(invalid="ignore", divide="ignore"):
        collinear = enough & ~(sref[:, 1] > collinear_tol * sref[:, 0])
    ok = enough & ~collinear
    C = np.swapaxes(Xc, 1, 2) @ Rc  # Σ x r^T, (N, 3, 3)
    R, _, _ = proper_rotation_svd(C)  # eq. 4–5, one batched SVD over all frames
    p = cx - np.einsum("nij,nj->ni", R, cr)
    resid = Xz - (np.einsum("nij,mj->nmi", R, np.where(np.isfinite(ref), ref, 0.0)) + p[:, None])
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt((np.einsum("nmi,nmi->nm", resid, resid) * w).sum(axis=1) / nv)
    R[~ok] = np.nan
    p[~ok] = np.nan
    rms = np.where(ok, rms, np.nan)
    if collinear.any():
        warnings.warn(
            f"{int(collinear.sum())} of {n} frames have >= 3 visible markers that are "
            "collinear in the reference; they are left NaN (see ClusterFit.collinear). "
            "Check the cluster design or which markers drop out.",
            DegenerateGeometryWarning,
            stacklevel=2,
        )
    return ClusterFit(R_G_M=R, p_G_M=p, rms=rms, n_visible=nv.astype(np.int64), collinear=collinear)


def cluster_reference(points_G: ArrayLike) -> NDArray[np.float64]:
    """Reference configuration of a marker cluster from a static stretch.

    The markers' mean positions over the stretch are taken as a first
    reference; every frame is fitted to it (:func:`fit_cluster`), the markers
    are mapped into that cluster frame and averaged again (so slight sway
    during the "static" stretch does not blur the shape). The result is
    expressed in a local frame M: origin at the markers' centroid, axes along
    the principal axes of the configuration (largest spread first), signs
    fixed so that marker 0 has non-negative x and y coordinates, and
    z = x × y (right-handed).

    Parameters
    ----------
    points_G : array_like, shape (N, M, 3)
        Cluster markers in G during a static stretch [m]; NaN allowed.

    Returns
    -------
    reference_M : ndarray, shape (M, 3)
        Marker positions in the cluster frame M [m].

    Raises
    ------
    DegenerateInputError
        If fewer than 3 markers, a marker is never visible, no frame has 3
        visible markers, or the markers are collinear.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> ref = np.array([[0.06, 0, 0], [0, 0.05, 0], [-0.06, 0, 0], [0, -0.05, 0.01]])
    >>> pts = ref[None] + [0.3, 0.4, 0.8] + 1e-4 * rng.standard_normal((200, 4, 3))
    >>> est = cluster_reference(pts)
    >>> d = lambda a: np.linalg.norm(a[:, None] - a[None], axis=2)  # inter-marker distances
    >>> bool(np.abs(d(est) - d(ref)).max() < 5e-5)
    True
    """
    X = np.asarray(points_G, dtype=float)
    if X.ndim != 3 or X.shape[2] != 3:
        raise DegenerateInputError(f"points_G has shape {X.shape}; expected (N, M, 3).")
    m = X.shape[1]
    if m < 3:
        raise DegenerateInputError(f"points_G has {m} markers; a cluster needs at least 3.")
    seen = np.isfinite(X).all(axis=2).any(axis=0)
    if not seen.all():
        raise DegenerateInputError(
            f"marker(s) {np.flatnonzero(~seen).tolist()} (0-based) are never visible in the "
            "static stretch; drop them or choose another stretch."
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ref = np.nanmean(np.where(np.isfinite(X).all(axis=2, keepdims=True), X, np.nan), axis=0)
    for _ in range(2):
        fit = fit_cluster(X, ref)
        good = np.isfinite(fit.rms)
        if not good.any():
            raise DegenerateInputError(
                "no frame of the static stretch has 3 non-collinear visible markers."
            )
        local = np.einsum("nji,nmj->nmi", fit.R_G_M[good], X[good] - fit.p_G_M[good][:, None])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ref = np.nanmean(local, axis=0)
    ref = ref - ref.mean(axis=0)
    _, s, Vt = np.linalg.svd(ref, full_matrices=True)
    if s[1] <= 1e-3 * s[0]:
        raise DegenerateInputError("the cluster markers are collinear; the cluster frame is undefined.")
    axes = Vt.copy()  # rows: principal axes
    for k in range(2):
        if ref[0] @ axes[k] < 0:
            axes[k] = -axes[k]
    axes[2] = np.cross(axes[0], axes[1])
    return ref @ axes.T
