"""Anatomical segment frames from landmarks: thigh (:func:`segment_frame`), shank, foot,
pelvis, and a cluster frame that means the same on the left and the right.

Thigh and shank follow ISB (Wu et al. 2002) with a choice of which landmark direction is kept
exactly (:data:`EXACT_AXES`); every frame is x anterior, y superior, z to the subject's right.
Inputs with NaN give NaN; degenerate landmarks give NaN and one
:class:`~imubio.errors.DegenerateGeometryWarning`.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateGeometryWarning, DegenerateInputError, ImubioError

__all__ = ["EXACT_AXES", "segment_frame", "cluster_frame", "foot_frame", "shank_frame", "pelvis_frame"]


#: Which of a thigh's or shank's two landmark directions its frame keeps exactly (the other is
#: made normal to it): ``"long"`` the segment's y (distal → proximal joint centre),
#: ``"mediolateral"`` its z (along the epicondyles or the malleoli). Wu et al. (2002) keep the
#: thigh's long axis and the shank's medio-lateral one; labs that define the shank by its long
#: axis choose ``"long"`` (docs/frames.md).
EXACT_AXES = ("long", "mediolateral")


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
