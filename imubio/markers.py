"""Marker clusters and segment frames.

The first dimension of every array is time; positions are in metres in the lab
frame G (z up) unless a name says otherwise; a missing marker sample is NaN.
Frames: M is a technical marker cluster's frame (defined by its reference
configuration), B the anatomical segment frame (the thigh, see
:func:`segment_frame`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateGeometryWarning, DegenerateInputError, ImubioError
from imubio.rotations import proper_rotation_svd
from imubio.signals import true_runs

__all__ = [
    "ClusterFit",
    "fit_cluster",
    "cluster_reference",
    "segment_frame",
    "fill_gaps",
    "gap_fraction",
    "pair_distance_ranges",
    "rigid_fit_rms",
    "cluster_frame",
    "foot_frame",
    "shank_frame",
    "pelvis_frame",
    "EXACT_AXES",
]

#: Which of a thigh's or shank's two landmark directions its frame keeps exactly (the other is
#: made normal to it): ``"long"`` the segment's y (distal → proximal joint centre),
#: ``"mediolateral"`` its z (along the epicondyles or the malleoli). Wu et al. (2002) keep the
#: thigh's long axis and the shank's medio-lateral one; labs that define the shank by its long
#: axis choose ``"long"`` (docs/frames.md).
EXACT_AXES = ("long", "mediolateral")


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


def segment_frame(
    proximal: ArrayLike,
    lateral_distal: ArrayLike,
    medial_distal: ArrayLike,
    side: str = "right",
    *,
    com_fraction: float = 0.4095,
    exact_axis: str = "long",
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Thigh frame B and its origin (the COM) from three anatomical markers.

    With GT = ``proximal`` (greater trochanter), LFE/MFE the lateral/medial
    femoral epicondyles and K = (LFE + MFE) / 2:

    - ``y_B`` = unit vector from K to GT (up along the thigh);
    - ``z_B`` = LFE − MFE for a right thigh (MFE − LFE for a left one), made
      perpendicular to ``y_B`` and normalised (points to the subject's right);
    - ``x_B = y_B × z_B`` (anterior); ``R_G_B = [x_B y_B z_B]`` as columns;
    - origin = GT + ``com_fraction`` · (K − GT) (segment COM; 0.4095 from the
      proximal end is de Leva 1996, male thigh).

    That keeps the long axis exact (``exact_axis="long"``, Wu et al. 2002). With
    ``exact_axis="mediolateral"`` the epicondyle line is kept instead: ``z_B`` =
    unit(LFE − MFE) (right), ``y_B`` = K → GT made perpendicular to it, ``x_B = y_B × z_B``.

    Vectorised over any leading dimensions. Inputs with NaN give NaN; finite
    but degenerate frames (coincident markers, or epicondyle line parallel to
    the thigh axis) give NaN and one :class:`DegenerateGeometryWarning`.

    Parameters
    ----------
    proximal, lateral_distal, medial_distal : array_like, shape (..., 3)
        GT, LFE and MFE positions in G [m].
    side : {"right", "left"}, default "right"
        Which thigh.
    com_fraction : float, default 0.4095
        COM position from GT towards K, as a fraction of the thigh length.
    exact_axis : {"long", "mediolateral"}, default "long"
        Which landmark direction the frame keeps exactly (:data:`EXACT_AXES`).

    Returns
    -------
    R_G_B : ndarray, shape (..., 3, 3)
        Orientation of B in G (``v_G = R_G_B @ v_B``).
    origin_G : ndarray, shape (..., 3)
        Origin of B (the COM) in G [m].

    Examples
    --------
    >>> import numpy as np
    >>> R_G_B, com = segment_frame([0, 0, 0.9], [0.05, 0, 0.5], [-0.05, 0, 0.5])
    >>> R_G_B + 0.0      # subject faces +y of G, right side towards +x
    array([[0., 0., 1.],
           [1., 0., 0.],
           [0., 1., 0.]])
    >>> np.round(com, 4) + 0.0
    array([0.    , 0.    , 0.7362])
    """
    gt = np.asarray(proximal, dtype=float)
    lfe = np.asarray(lateral_distal, dtype=float)
    mfe = np.asarray(medial_distal, dtype=float)
    for a, nm in ((gt, "proximal"), (lfe, "lateral_distal"), (mfe, "medial_distal")):
        if a.ndim < 1 or a.shape[-1] != 3:
            raise DegenerateInputError(f"{nm} has shape {a.shape}; expected (..., 3).")
    if side not in ("right", "left"):
        raise ImubioError(f"side = {side!r}; expected 'right' or 'left'.")
    _check_exact_axis(exact_axis)
    gt, lfe, mfe = np.broadcast_arrays(gt, lfe, mfe)
    knee = 0.5 * (lfe + mfe)
    yv = gt - knee
    zv = lfe - mfe if side == "right" else mfe - lfe
    if exact_axis == "mediolateral":
        R = _frame_keeping_z(yv, zv)
        _warn_degenerate(R, np.isfinite(R).all(axis=(-2, -1)), gt, lfe, mfe,
                         message="coincident markers or an epicondyle line parallel to the thigh axis")
        return R, gt + float(com_fraction) * (knee - gt)
    with np.errstate(invalid="ignore", divide="ignore"):
        ly = np.linalg.norm(yv, axis=-1, keepdims=True)
        y = yv / ly
        zp = zv - np.sum(zv * y, axis=-1, keepdims=True) * y
        lz = np.linalg.norm(zp, axis=-1, keepdims=True)
        z = zp / lz
        bad = (ly[..., 0] <= 1e-9) | (lz[..., 0] <= 1e-6 * np.maximum(np.linalg.norm(zv, axis=-1), 1e-300))
    finite = np.isfinite(gt).all(-1) & np.isfinite(lfe).all(-1) & np.isfinite(mfe).all(-1)
    bad = bad & finite
    x = np.cross(y, z)
    R = np.stack([x, y, z], axis=-1)
    origin = gt + float(com_fraction) * (knee - gt)
    if bad.any():
        R[bad] = np.nan
        origin = origin.copy()
        origin[bad] = np.nan
        warnings.warn(
            f"{int(bad.sum())} frame(s) have coincident markers or an epicondyle line "
            "parallel to the thigh axis; their segment frame is NaN. Check the labels.",
            DegenerateGeometryWarning,
            stacklevel=2,
        )
    return R, origin


def fill_gaps(x: ArrayLike, fs: float, max_gap_s: float) -> NDArray[np.float64]:
    """Fill short interior gaps by cubic-spline interpolation.

    Each channel (every trailing index of ``x``) is interpolated with a
    not-a-knot cubic spline through its valid samples; only interior NaN runs
    of at most ``max_gap_s`` (a run of n missing samples lasts n / fs) are
    filled. Longer gaps, and NaN at the start or end, stay NaN.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Time series sampled at ``fs`` (e.g. markers (N, M, 3) [m]); NaN = missing.
    fs : float
        Sampling rate [Hz].
    max_gap_s : float
        Longest gap to fill [s].

    Returns
    -------
    x_filled : ndarray, shape (N, ...)
        Copy of ``x`` with the short gaps filled.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(10) / 100.0
    >>> x = t**3
    >>> x[[3, 4]] = np.nan                       # 20 ms gap
    >>> bool(np.allclose(fill_gaps(x, 100.0, max_gap_s=0.05), t**3))
    True
    >>> int(np.isnan(fill_gaps(x, 100.0, max_gap_s=0.01)).sum())
    2
    """
    from imubio.signals.sampling import _check_fs

    fs = _check_fs(fs)
    x = np.asarray(x, dtype=float)
    if x.ndim < 1 or x.shape[0] == 0:
        raise DegenerateInputError(f"x has shape {x.shape}; expected (N, ...) with N >= 1.")
    X = x.reshape(x.shape[0], -1).copy()
    n = X.shape[0]
    t = np.arange(n) / fs
    max_n = int(np.floor(float(max_gap_s) * fs + 1e-9))
    miss_all = np.isnan(X)
    for c in np.flatnonzero(miss_all.any(axis=0)):  # channels, not samples
        miss = miss_all[:, c]
        ok = ~miss
        if ok.sum() < 2:
            continue
        starts, stops = true_runs(miss)  # stops exclusive
        keep = (starts > 0) & (stops < n) & (stops - starts <= max_n)
        if not keep.any():
            continue
        lengths = stops[keep] - starts[keep]
        within = np.arange(lengths.sum()) - np.repeat(lengths.cumsum() - lengths, lengths)
        idx = np.repeat(starts[keep], lengths) + within
        if ok.sum() >= 3:
            from scipy import interpolate  # on first use: see imubio.signals.Resampler

            X[idx, c] = interpolate.CubicSpline(t[ok], X[ok, c])(t[idx])
        else:
            X[idx, c] = np.interp(t[idx], t[ok], X[ok, c])
    return X.reshape(x.shape)


def gap_fraction(x: ArrayLike) -> NDArray[np.float64]:
    """Fraction of samples missing, per marker.

    Parameters
    ----------
    x : array_like, shape (N, M, 3) or (N, 3)
        Marker trajectories; a sample is missing if any coordinate is NaN.

    Returns
    -------
    fraction : ndarray, shape (M,) (or () for (N, 3) input)
        Missing fraction in [0, 1] per marker.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.zeros((4, 2, 3))
    >>> x[0, 1, 2] = np.nan
    >>> gap_fraction(x)
    array([0.  , 0.25])
    """
    x = np.asarray(x, dtype=float)
    if x.ndim < 2 or x.shape[-1] != 3 or x.shape[0] == 0:
        raise DegenerateInputError(f"x has shape {x.shape}; expected (N, M, 3) or (N, 3), N >= 1.")
    return np.isnan(x).any(axis=-1).mean(axis=0)


# --------------------------------------------------------------------------------------
# rigidity of a cluster, and frames of other segments
# --------------------------------------------------------------------------------------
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
    import pandas as pd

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


def _unit(v):
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _side_sign(side: str) -> float:
    if side not in ("right", "left"):
        raise ImubioError(f"side = {side!r}; expected 'right' or 'left'.")
    return 1.0 if side == "right" else -1.0


def _check_exact_axis(exact_axis: str) -> None:
    if exact_axis not in EXACT_AXES:
        raise ImubioError(f"exact_axis = {exact_axis!r}; expected one of {', '.join(map(repr, EXACT_AXES))}.")


def _frame_keeping_z(long_v, ml_v):
    """[x y z] with z = unit(ml_v) exactly, y = long_v made normal to z, x = y × z; NaN where
    degenerate (long_v along ml_v, or a zero vector)."""
    z = _unit(ml_v)
    y = _unit(long_v - np.sum(long_v * z, axis=-1, keepdims=True) * z)
    with np.errstate(invalid="ignore"):
        flat = (np.linalg.norm(long_v - np.sum(long_v * z, axis=-1, keepdims=True) * z, axis=-1)
                <= 1e-6 * np.linalg.norm(long_v, axis=-1))
    R = np.stack([np.cross(y, z), y, z], axis=-1)
    R[flat] = np.nan
    return R


def _frame_keeping_y(long_v, ml_v):
    """[x y z] with y = unit(long_v) exactly, z = ml_v made normal to y, x = y × z; NaN where
    degenerate."""
    y = _unit(long_v)
    zp = ml_v - np.sum(ml_v * y, axis=-1, keepdims=True) * y
    z = _unit(zp)
    with np.errstate(invalid="ignore"):
        flat = np.linalg.norm(zp, axis=-1) <= 1e-6 * np.linalg.norm(ml_v, axis=-1)
    R = np.stack([np.cross(y, z), y, z], axis=-1)
    R[flat] = np.nan
    return R


def _frame_from_axes(x, z, what: str):
    """R with columns x, y = z × x, z (x, z unit and perpendicular); NaN where degenerate."""
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=-1)
    finite = np.isfinite(R).all(axis=(-2, -1))
    return R, finite


def cluster_frame(points_ref: ArrayLike, side: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A frame of a three-or-more-marker cluster that means the same on the left and right.

    From the first three markers p0, p1, p2 (same order on both sides, e.g. heel, toe,
    fifth metatarsal): ``x = unit(p1 − p0)``; ``u`` = the part of ``p2 − p0``
    perpendicular to x, normalised; ``z = u`` on the right side and ``z = −u`` on the
    left; ``y = z × x``. The mirror between sides is thus handled by the sign of the one
    axis that crosses the sagittal plane: a left cluster laid out as the mirror image of a
    right one gets a right-handed frame whose x, y, z point the same anatomical way (for
    a foot with p2 lateral: x anterior, y up, z to the subject's right on both feet),
    where :func:`cluster_reference`'s principal axes are mirrored between sides.

    Parameters
    ----------
    points_ref : array_like, shape (..., M, 3), M >= 3
        Cluster markers [m] (a reference shape or per-frame positions).
    side : {"right", "left"}

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
        The frame's axes as columns, in the coordinates of ``points_ref``.
    origin : ndarray, shape (..., 3)
        p0 [m].

    Examples
    --------
    >>> import numpy as np
    >>> right = np.array([[0.0, 0, 0], [0.25, 0, 0], [0.18, 0, 0.05]])   # x fwd, z right
    >>> left = right * [1, 1, -1]                                        # its mirror image
    >>> R_r, _ = cluster_frame(right, "right"); R_l, _ = cluster_frame(left, "left")
    >>> bool(np.allclose(R_r, np.eye(3)) and np.allclose(R_l, np.eye(3)))
    True
    """
    P = np.asarray(points_ref, dtype=float)
    if P.ndim < 2 or P.shape[-1] != 3 or P.shape[-2] < 3:
        raise DegenerateInputError(f"points_ref has shape {P.shape}; expected (..., M, 3), M >= 3.")
    sgn = _side_sign(side)
    p0, p1, p2 = P[..., 0, :], P[..., 1, :], P[..., 2, :]
    x = _unit(p1 - p0)
    v = p2 - p0
    u = _unit(v - np.sum(v * x, axis=-1, keepdims=True) * x)
    R, ok = _frame_from_axes(x, sgn * u, "cluster")
    _warn_degenerate(R, ok, p0, p1, p2, message="cluster markers 0, 1, 2 are collinear or coincide")
    return R, p0


def _warn_degenerate(R, ok, *pts, message):
    finite = np.all([np.isfinite(p).all(axis=-1) for p in pts], axis=0)
    bad = finite & ~ok
    if np.any(bad):
        warnings.warn(f"{int(np.sum(bad))} frame(s): {message}; their frame is NaN.",
                      DegenerateGeometryWarning, stacklevel=3)


def foot_frame(toe: ArrayLike, heel: ArrayLike, fifth_metatarsal: ArrayLike,
               side: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Foot frame from three shoe or skin markers: toe tip, heel (calcaneus), 5th metatarsal head.

    ISB gives no foot frame for these markers (Wu et al. 2002 stop at the ankle), so this
    one follows the ISB axis convention (x anterior, y superior, z to the subject's right,
    the same on both sides) with the definition used by gait-analysis foot models with
    three markers: origin = heel (FCC);
    ``x = unit(TOE − FCC)`` (the foot's long axis, anterior);
    ``z`` = the part of ``FM5 − FCC`` perpendicular to x, normalised, for a right foot
    (FM5 is lateral = right), its negative for a left foot; ``y = z × x`` (superior,
    normal to the plane of the three markers). It is :func:`cluster_frame` with the
    markers in the order heel, toe, FM5.

    Parameters
    ----------
    toe, heel, fifth_metatarsal : array_like, shape (..., 3)
        TOE, FCC and FM5 positions [m].
    side : {"right", "left"}

    Returns
    -------
    R_G_B : ndarray, shape (..., 3, 3)
        The foot's segment frame B in the markers' frame G (columns x, y, z).
    origin_G : ndarray, shape (..., 3)
        The heel marker [m].

    Examples
    --------
    >>> import numpy as np
    >>> R, o = foot_frame([0.25, 0, 0.02], [0, 0, 0.02], [0.18, 0.05, 0.02], "left")
    >>> R.round(6) + 0.0     # lab x forward, y left, z up: foot x fwd, y up, z right (lab −y)
    array([[ 1.,  0.,  0.],
           [ 0.,  0., -1.],
           [ 0.,  1.,  0.]])
    """
    pts = np.stack(np.broadcast_arrays(np.asarray(heel, float), np.asarray(toe, float),
                                       np.asarray(fifth_metatarsal, float)), axis=-2)
    return cluster_frame(pts, side)


def shank_frame(lateral_malleolus: ArrayLike, medial_malleolus: ArrayLike,
                lateral_condyle: ArrayLike, medial_condyle: ArrayLike,
                side: str, *, exact_axis: str = "mediolateral"
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Shank (tibia/fibula) frame, ISB (Wu et al. 2002, J Biomech 35:543, §2.3.3).

    IM = midpoint of the malleoli (origin), IC = midpoint of the tibial condyles.
    ``z`` = unit(LM − MM) for a right leg (MM − LM for a left one): to the subject's
    right; ``x`` = unit((IC − IM) × z): perpendicular to the torsional plane through IM,
    IC and the malleolar line, anterior; ``y = z × x`` (superior, close to IM → IC).

    That keeps the malleolar line exact (``exact_axis="mediolateral"``, ISB). With
    ``exact_axis="long"`` the long axis is kept instead: ``y`` = unit(IC − IM) exactly,
    ``z`` = the malleolar line made perpendicular to it, ``x = y × z``. ``x`` is the same
    in both (normal to the torsional plane); the two differ by a turn about it, the
    malleolar line's tilt from the plane normal to IM → IC (atan(12/72) ≈ 9.5° for
    malleoli 12 mm apart in height over 72 mm).

    Parameters
    ----------
    lateral_malleolus, medial_malleolus, lateral_condyle, medial_condyle : array_like, shape (..., 3)
        LM, MM, LC, MC [m].
    side : {"right", "left"}
    exact_axis : {"mediolateral", "long"}, default "mediolateral"
        Which landmark direction the frame keeps exactly (:data:`EXACT_AXES`).

    Returns
    -------
    R_G_S : ndarray, shape (..., 3, 3)
        Shank frame (columns x, y, z).
    origin_G : ndarray, shape (..., 3)
        IM [m].

    Examples
    --------
    >>> import numpy as np
    >>> R, o = shank_frame([0.04, 0, 0.08], [-0.03, 0, 0.08], [0.05, 0, 0.48], [-0.04, 0, 0.48], "right")
    >>> R.round(6) + 0.0    # subject faces lab +y, right side to lab +x
    array([[0., 0., 1.],
           [1., 0., 0.],
           [0., 1., 0.]])
    """
    lm, mm, lc, mc = np.broadcast_arrays(*(np.asarray(a, float) for a in
                                           (lateral_malleolus, medial_malleolus,
                                            lateral_condyle, medial_condyle)))
    if lm.shape[-1:] != (3,):
        raise DegenerateInputError(f"landmarks have shape {lm.shape}; expected (..., 3).")
    _check_exact_axis(exact_axis)
    im, ic = 0.5 * (lm + mm), 0.5 * (lc + mc)
    if exact_axis == "long":
        R = _frame_keeping_y(ic - im, _side_sign(side) * (lm - mm))
        _warn_degenerate(R, np.isfinite(R).all(axis=(-2, -1)), lm, mm, lc, mc,
                         message="the malleolar line is parallel to the shank axis or markers coincide")
        return R, im
    z = _unit(_side_sign(side) * (lm - mm))
    x = _unit(np.cross(ic - im, z))
    R, ok = _frame_from_axes(x, z, "shank")
    _warn_degenerate(R, ok, lm, mm, lc, mc,
                     message="the malleolar line is parallel to the shank axis or markers coincide")
    return R, im


def pelvis_frame(right_asis: ArrayLike, left_asis: ArrayLike, right_psis: ArrayLike,
                 left_psis: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Pelvis frame, ISB (Wu et al. 2002, §2.3.1), origin at the mid-ASIS point.

    ``z`` = unit(RASIS − LASIS) (right); ``x`` = the part of mid-ASIS − mid-PSIS
    perpendicular to z, normalised (anterior, in the plane of the ASISs and the
    mid-PSIS point); ``y = z × x`` (superior). ISB puts the origin at the hip joint
    centre; the mid-ASIS point is returned instead (no hip centre from these markers);
    the axes are ISB's. No side: the pelvis is one segment.

    Parameters
    ----------
    right_asis, left_asis, right_psis, left_psis : array_like, shape (..., 3)
        RASIS, LASIS, RPSIS, LPSIS [m].

    Returns
    -------
    R_G_P : ndarray, shape (..., 3, 3)
        Pelvis frame (columns x, y, z).
    origin_G : ndarray, shape (..., 3)
        Mid-ASIS point [m].

    Examples
    --------
    >>> import numpy as np
    >>> R, o = pelvis_frame([0.12, 0.05, 1], [-0.12, 0.05, 1], [0.04, -0.1, 1.05], [-0.04, -0.1, 1.05])
    >>> R.round(3) + 0.0    # subject faces lab +y; x tilted 18° down by the higher PSIS
    array([[ 0.   ,  0.   ,  1.   ],
           [ 0.949,  0.316,  0.   ],
           [-0.316,  0.949,  0.   ]])
    """
    ra, la, rp, lp = np.broadcast_arrays(*(np.asarray(a, float) for a in
                                           (right_asis, left_asis, right_psis, left_psis)))
    if ra.shape[-1:] != (3,):
        raise DegenerateInputError(f"landmarks have shape {ra.shape}; expected (..., 3).")
    z = _unit(ra - la)
    v = 0.5 * (ra + la) - 0.5 * (rp + lp)
    x = _unit(v - np.sum(v * z, axis=-1, keepdims=True) * z)
    R, ok = _frame_from_axes(x, z, "pelvis")
    _warn_degenerate(R, ok, ra, la, rp, lp, message="the ASIS and PSIS markers are collinear")
    return R, 0.5 * (ra + la)
