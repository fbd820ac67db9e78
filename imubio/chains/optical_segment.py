"""The segment from the optical system, for the chain aligned from motion (:mod:`imubio.chains.motion`).

Orientation q_G_B, R_G_B and ω_B of the segment in each trial (:func:`segment_orientation`): from a
rigid body's pose table, a marker cluster's own frame, or a segment frame built from named
landmarks (:data:`LANDMARK_ROLES`), tracked in every frame or placed in the cluster; and the common
low-pass cut-off (:func:`choose_cutoff`). Importable from :mod:`imubio.chains.motion` too.
"""

from __future__ import annotations

import warnings

import numpy as np

from imubio import kinematics, markers, rotations, signals
from imubio.contract import SegmentTrial
from imubio.errors import DegenerateInputError, StudyError
from imubio.study import LANDMARKS, Recording, Study
from imubio.study.recordings import load_markers, load_pose

#: The landmark roles each anatomical segment kind needs, in the order its frame takes them.
LANDMARK_ROLES = {k: v for k, v in LANDMARKS.items() if v}
_FRAMES = {
    "thigh": lambda p, seg: markers.segment_frame(*p, seg.side, exact_axis=seg.exact_axis or "long")[0],
    "shank": lambda p, seg: markers.shank_frame(*p, seg.side, exact_axis=seg.exact_axis or "mediolateral")[0],
    "foot": lambda p, seg: markers.foot_frame(*p, seg.side)[0],
    "pelvis": lambda p, seg: markers.pelvis_frame(*p)[0],
}


# ---------------------------------------------------------------------- optical
def _landmark_labels(study: Study) -> list[str]:
    seg = study.segment
    roles = LANDMARK_ROLES[seg.kind]
    missing = [r for r in roles if r not in seg.landmarks]
    if missing:
        raise StudyError(f"segment.kind is {seg.kind!r}, whose frame needs the landmarks "
                         f"{', '.join(roles)}; segment.landmarks lacks {', '.join(missing)}")
    return [seg.landmarks[r] for r in roles]


def _marker_pose(study: Study, rec: Recording):
    """(time, fs, R_G_B, fit_rms, frame text) from the markers of ``rec``."""
    seg = study.segment
    trial = load_markers(rec)
    fs = float(trial.point_rate)

    def points(labels):
        xyz = trial.markers(list(labels))
        never = [lab for k, lab in enumerate(labels) if not np.isfinite(xyz[:, k]).all(axis=1).any()]
        if never:  # named here: the frame's own error would give indices into a list
            raise DegenerateInputError(
                f"trial {rec.name!r} ({rec.markers_file}): marker(s) {never} (segment."
                f"{'cluster' if set(never) <= set(seg.cluster) else 'landmarks'}) are never seen in the "
                "recording (every sample empty); the segment's frame needs them: check the labels against "
                "the file (python -m imubio inspect), or track the segment with markers it has")
        return markers.fill_gaps(xyz, fs, study.max_gap_s)

    cluster = list(seg.cluster)
    if seg.kind == "cluster":
        if len(cluster) < 3:
            raise StudyError(f"segment.kind is 'cluster' but segment.cluster names {cluster}; "
                             "the cluster's frame needs at least 3 markers")
        pts = points(cluster)
        ref = markers.cluster_reference(pts)
        fit = markers.fit_cluster(pts, ref)
        R_M_C, _ = markers.cluster_frame(ref, seg.side)
        return (trial.point_time, fs, fit.R_G_M @ R_M_C, fit.rms,
                f"the cluster's own frame ({', '.join(cluster[:3])}: x from the first to the second, "
                f"the third in the x–y plane, {seg.side} side), tracked by a rigid fit")
    if seg.kind not in LANDMARK_ROLES:
        raise StudyError(f"segment.kind is {seg.kind!r}; expected one of "
                         f"{', '.join([*LANDMARK_ROLES, 'cluster', 'rigid_body'])}")
    labels = _landmark_labels(study)
    lm = points(labels)
    frame = _FRAMES[seg.kind]
    with warnings.catch_warnings():  # rigid_fit_rms needs 3 visible markers; fewer is NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        if not cluster or set(cluster) <= set(labels):
            # the landmarks are tracked themselves: the frame from them, frame by frame
            R = frame(tuple(lm[:, i] for i in range(len(labels))), seg)
            return (trial.point_time, fs, R, markers.rigid_fit_rms(lm), f"{seg.kind} frame from "
                    f"the landmarks {', '.join(labels)} in every frame")
        # technical cluster tracked; landmarks placed in it from the recording's average
        pts = points(cluster)
        ref = markers.cluster_reference(pts)
        fit = markers.fit_cluster(pts, ref)
        lm_M = np.nanmean(np.einsum("nji,nmj->nmi", fit.R_G_M, lm - fit.p_G_M[:, None]), axis=0)
    R_M_B = frame(tuple(lm_M[i] for i in range(len(labels))), seg)
    return (trial.point_time, fs, fit.R_G_M @ R_M_B, fit.rms,
            f"{seg.kind} frame from the landmarks {', '.join(labels)} placed in the cluster "
            f"{', '.join(cluster)} (their average over the recording), tracked by a rigid fit")


def segment_orientation(study: Study, rec: Recording, cutoff_hz: float | None = None) -> SegmentTrial:
    """Orientation q_G_B and ω_B of the segment in ``rec`` from the optical system.

    ``segment.kind = "rigid_body"``: the pose table (``pose_files.read_pose_table`` with
    ``study.optical``). Markers (C3D): gaps up to ``filters.max_gap_s`` filled, then

    * ``"cluster"`` — the cluster fitted frame by frame to its average shape, its frame
      by :func:`imubio.markers.cluster_frame` (the same anatomical sense left and right);
    * ``"thigh"``, ``"shank"``, ``"foot"``, ``"pelvis"`` — the segment frame from the named
      landmarks (:data:`LANDMARK_ROLES`; ``markers.segment_frame``, ``shank_frame``,
      ``foot_frame``, ``pelvis_frame``): in every frame when the cluster is empty or made
      of the landmarks; else the landmarks are placed in the cluster (their average over
      the recording, since there are no static poses) and follow its rigid fit.

    With ``cutoff_hz`` the quaternions are low-pass filtered (zero-phase, gap by gap) as
    in ``pipeline.marker_kinematics``; ω_B follows by ``kinematics.angular_velocity``.

    Parameters
    ----------
    study : Study
    rec : Recording
    cutoff_hz : float, optional
        Low-pass of the pose [Hz]; None keeps the pose as recorded.

    Returns
    -------
    imubio.contract.SegmentTrial
        With ``fit_rms`` (None for a rigid body) and ``frame``; no COM (``com_G``, ``f_com_B``
        and ``gaps`` None: no static pose places it).

    Examples
    --------
    >>> from imubio.study import load_study
    >>> study = load_study("data/real/gaitmap/study_left_foot.toml")
    >>> seg = segment_orientation(study, study.trials[0], cutoff_hz=8.0)
    >>> seg.fs, seg.omega_B.shape, seg.frame
    (100.0, (3870, 3), 'foot frame from the landmarks L_TOE, L_FCC, L_FM5 in every frame')
    """
    kind = study.segment.kind
    if kind == "rigid_body":
        time, fs, q = load_pose(study, rec)
        fit_rms, how = None, "the rigid body's own frame (the pose table's quaternions)"
    else:
        time, fs, R_G_B, fit_rms, how = _marker_pose(study, rec)
        q = rotations.quat_from_matrix(R_G_B)
    q = rotations.quat_unwrap(q)
    if cutoff_hz is not None:
        q = signals.lowpass_runs(q, fs, cutoff_hz)
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
    omega_B = kinematics.angular_velocity(q, fs, frame="body")
    return SegmentTrial(rec.name, np.asarray(time, float), fs, rotations.matrix_from_quat(q), q, omega_B,
                        None if cutoff_hz is None else float(cutoff_hz), how, fit_rms=fit_rms)


def choose_cutoff(study: Study, segment: SegmentTrial) -> tuple[float, str]:
    """The common low-pass cut-off [Hz] and where it comes from.

    ``filters.marker_cutoff_hz`` when the study sets it; else Winter's residual analysis
    (``signals.residual_analysis``) on the optical quaternion components, pooled over every
    gap-free stretch (dropouts do not pick the stretch), grid 1 Hz … min(20 Hz, 0.4 fs).
    """
    if study.marker_cutoff_hz is not None:
        return float(study.marker_cutoff_hz), "filters.marker_cutoff_hz"
    if not np.isfinite(segment.q_G_B).all(axis=1).any():
        raise DegenerateInputError(f"trial {segment.name!r}: no optical sample; nothing to filter")
    grid = np.arange(1.0, min(20.0, 0.4 * segment.fs) + 1e-9, 0.5)
    _, _, fc = signals.residual_analysis(segment.q_G_B, segment.fs, grid)  # pooled over every stretch
    return fc, "residual analysis of the optical quaternions"
