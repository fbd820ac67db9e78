"""Joint angles from two IMUs against the markers: one study per sensor, one joint.

Two single-sensor studies of the same session (the proximal segment's, e.g. the thigh's
``study.toml``, and the distal one's, e.g. ``study_shank.toml``, naming the same trials)
each run through their chain (:func:`imubio.chains.pipeline.run` or :func:`imubio.chains.motion.run`);
their results answer the same calls (:class:`imubio.contract.ChainResult`), which is all
this module uses. Per trial:

1. **Each segment from its IMU alone.** The calibrated IMU (``imu_in_si``: ω_S, f_S on the
   optical clock, nothing bridged) goes through the outlook's 6-D filter
   (:func:`imubio.chains.orientation.orientation_vqf`), and into its segment by the study's
   R_B_S: ``R_E_B = R_E_S · R_B_Sᵀ``. Each filter's earth frame E has z up and a heading of
   its own, unknown.
2. **Headings made to agree.** The two filters' headings differ by an unknown turn about
   the vertical; joint angles need it (a common turn of both segments changes no joint
   angle, so only the relative heading matters). Over the still start of the trial
   (:func:`still_start`), the distal segment's IMU orientation is turned about the vertical
   by one constant:

   * ``heading="markers"`` (the default, for validation): so that its heading relative
     to the proximal segment is the markers' one — each IMU segment's heading offset
     against its marker segment (:func:`imubio.chains.orientation.heading_offset`, circular
     mean over the still start), and the difference applied. It costs a marker frame at
     the start of each trial, and nothing in accuracy beyond the markers' own noise there.
   * ``heading="parallel_axes"`` (no markers): so that the two segments' medio-lateral
     axes z_B, projected on the horizontal plane, are parallel over the still start. It
     costs the joint's true axial rotation (and part of its ab/adduction) at the start:
     whatever the knee's internal rotation is in the seated start, it is taken as zero,
     and the angles carry that bias through the trial; flexion is barely touched, as it
     is about the (horizontal) medio-lateral axis itself.
   * ``heading="flexion_axis"`` (no markers): so that the joint's flexion axis, identified from
     the two gyros during the trial (:func:`flexion_axis`, :func:`imubio.hinge_axis.hinge_axes`;
     Seel, Raisch and Schauer 2014, *IMU-based joint angle measurement for gait analysis*,
     Sensors 14:6891), is one line in space: first pointed the same way from both segments
     over the still start (:func:`flexion_axis_turn`), then the turn and both axes refined
     together over the trial up to any gyro's rail (:func:`imubio.hinge_axis.hinge_heading`).
     The axis is a physical line, wherever the segments' frames put their own axes, so the
     seated rotation is not assumed. It needs the trial to move the joint, and it costs what
     the movement leaves undetermined: a shank that stays near vertical (8–24° on the twin's
     rises) turns its axis about its own long axis almost as the heading does, so the turn is
     off by 0.02–2.4° on the twin's natural rises (docs/joint_angles.md); and the twin's knee is
     no hinge (its axial rotation moves by 5–8° through a rise).
   * ``heading="joint_centre"`` (no markers): so that the knee's centre, one point of both
     segments, accelerates alike seen from either IMU (:func:`joint_centre`,
     :func:`imubio.hinge_axis.centre_heading`; Seel, Raisch and Schauer 2014's second constraint):
     the centre from each sensor and the turn fitted together over the trial up to any gyro's rail,
     from the accelerometers and gyros low-passed at :data:`CENTRE_CUTOFF_HZ`, each sensor's
     orientation its gyro integrated from the still start's inclination. It assumes a joint
     with a fixed centre, not a hinge, so the knee's coupled axial rotation costs it nothing; it
     needs the centre to accelerate horizontally (the knee goes forward and back in a
     sit-to-stand). On the twin's natural rises the turn is off the markers' by 0.1–0.7°.

3. **Joint angles** by the ISB JCS (:func:`imubio.joints.joint_angles`) from the two IMU
   segments and from the two marker segments (``segment_pose``), on the proximal
   study's marker samples (the IMU orientations resampled there), compared over the
   samples where both are finite, 0.5 s edges left out: RMSE and Pearson r per angle,
   the peak flexion of each; across trials, Bland–Altman of the peak flexion.

Steps 1 and 2 live in :mod:`~imubio.chains.joint_headings`, step 3's tables and files in
:mod:`~imubio.chains.joint_tables`; every name is importable from here. Arrays are time-first;
angles in degrees. Nothing here writes files (but :func:`write_angles`).
"""

from __future__ import annotations

import warnings

import numpy as np

from imubio import joints, rotations
from imubio.chains.joint_headings import (  # noqa: F401 (steps 1 and 2; the tests call them as joint_imu.*)
    CENTRE_CUTOFF_HZ,
    RAIL_GUARD_S,
    STILL_MARGIN_S,
    STILL_MIN_S,
    STILL_OMEGA_DPS,
    _flexion_axis_heading,
    _gyro_rate_dps,
    _heading,
    _imu_segment_quat,
    _on,
    _on_quat,
    _parallel_axes_turn,
    _saturated_on,
    flexion_axis,
    flexion_axis_turn,
    imu_segment_orientation,
    joint_centre,
    still_start,
)
from imubio.chains.joint_tables import (  # noqa: F401 (step 3's results; the runner and notebook 09 call them as joint_imu.*)
    JointTrial,
    angles_table,
    joint_figures,
    joint_table,
    peak_flexion_agreement,
    unclipped,
    write_angles,
)
from imubio.chains.orientation import remove_heading_offset
from imubio.errors import AnatomyWarning, DataQualityWarning, DegenerateInputError, StudyError

__all__ = ["HEADINGS", "JointTrial", "imu_segment_orientation", "still_start", "flexion_axis",
           "flexion_axis_turn", "joint_centre", "compare_joint_trial",
           "compare_joint", "joint_table", "peak_flexion_agreement", "compare_session", "unclipped",
           "joint_figures"]

#: How the two IMUs' headings are made to agree (module notes).
HEADINGS = ("markers", "parallel_axes", "flexion_axis", "joint_centre")
#: Samples at each end of a trial left out of the comparison [s] (as imubio.comparison).
EDGE_S = 0.5


#: Knee flexion from the markers below this [°] in a twentieth of a trial: no knee does it (it
#: hyperextends by 10–15° at most); the segment frames are built from wrong landmarks.
KNEE_FLEXION_FLOOR_DEG = -30.0


def _knee_plausible(name: str, flexion_deg: np.ndarray, thigh, shank) -> None:
    """Warn when the markers' knee flexion is impossible: the thigh's or shank's landmarks swapped
    (condyles for malleoli, proximal for distal) or a side given wrongly make it read −80° and more."""
    finite = flexion_deg[np.isfinite(flexion_deg)]
    if finite.size < 20:
        return
    low = float(np.percentile(finite, 5))
    if low < KNEE_FLEXION_FLOOR_DEG:
        warnings.warn(
            f"trial {name!r}: the knee's flexion from the markers reads {low:.0f}° or less in a twentieth of the "
            f"trial (median {float(np.median(finite)):.0f}°), where a knee hyperextends by 10–15° at most: a "
            f"segment's landmarks are swapped (the shank's condyles and malleoli: segment.landmarks of "
            f"{shank.name!r}; the thigh's proximal and distal markers) or segment.side is wrong "
            f"({thigh.name!r}: {thigh.side}, {shank.name!r}: {shank.side}); its angles are not to be trusted",
            AnatomyWarning, stacklevel=3)


def compare_joint_trial(proximal, distal, name: str, *, joint: str = "knee", heading: str = "markers",
                        offline: bool = False) -> JointTrial:
    """Joint angles of one trial from the two IMUs against the markers (module notes).

    Parameters
    ----------
    proximal, distal : imubio.contract.ChainResult
        The chains' results on the proximal and the distal segment's study of the same
        session (e.g. thigh and shank for the knee); both name the trial ``name``.
    name : str
    joint : {"knee", "hip", "ankle"}
    heading : {"markers", "parallel_axes", "flexion_axis", "joint_centre"}
        How the two IMUs' headings are made to agree (:data:`HEADINGS`, module notes).
    offline : bool
        VQF's acausal variant.

    Returns
    -------
    JointTrial
    """
    if heading not in HEADINGS:
        raise DegenerateInputError(f"heading is {heading!r}; expected one of {', '.join(HEADINGS)}")
    for res, which in ((proximal, "proximal"), (distal, "distal")):
        if name not in res.trial_names:
            raise StudyError(f"trial {name!r} is not in the {which} study ({res.study.path}); it has "
                             f"{', '.join(res.trial_names)}. The two studies must name the same trials")
    side_p, side_d = proximal.study.segment.side, distal.study.segment.side
    if side_p != side_d:
        raise StudyError(f"the proximal study's segment ({proximal.study.segment.name}, {proximal.study.path}) is "
                         f"on the {side_p} side and the distal one's ({distal.study.segment.name}, "
                         f"{distal.study.path}) on the {side_d}; a joint joins two segments of one side: correct "
                         "segment.side of the wrong one, or compare the studies of one leg")
    time, _, R_G_Bp = proximal.segment_pose(name)
    time_d, _, R_G_Bd = distal.segment_pose(name)
    if len(time_d) != len(time) or not np.allclose(time_d, time, atol=1e-9):
        R_G_Bd = _on(time_d, R_G_Bd, time)
    t_p, _, q_E_Bp = _imu_segment_quat(proximal, name, offline=offline)
    t_d, _, q_E_Bd = _imu_segment_quat(distal, name, offline=offline)
    R_E_Bp, R_E_Bd = _on_quat(t_p, q_E_Bp, time), _on_quat(t_d, q_E_Bd, time)
    # the still start from both gyros' |ω| on the marker samples: the gyros, not the filter's
    # orientation, whose start-up transient reads tens of °/s while the segments are still
    rates = [_gyro_rate_dps(res, name, time) for res in (proximal, distal)]
    still = still_start(time, np.column_stack(rates), name)
    mask = np.zeros(len(time), bool)
    mask[still] = True
    saturated = _saturated_on(proximal, name, t_p, time) | _saturated_on(distal, name, t_d, time)
    if heading == "markers":
        ok = mask & np.isfinite(R_G_Bp).all(axis=(1, 2)) & np.isfinite(R_G_Bd).all(axis=(1, 2))
        ok &= np.isfinite(R_E_Bp).all(axis=(1, 2)) & np.isfinite(R_E_Bd).all(axis=(1, 2))
        if not ok.any():
            raise DegenerateInputError(f"trial {name!r}: no marker frame of both segments in the still "
                                       "start; heading='markers' needs them there")
        # each IMU segment's heading against its marker segment; the distal one turned by
        # the difference, so that the relative heading is the markers'
        turn = _heading(R_E_Bd, R_G_Bd, ok) - _heading(R_E_Bp, R_G_Bp, ok)
    elif heading == "parallel_axes":
        ok = mask & np.isfinite(R_E_Bp).all(axis=(1, 2)) & np.isfinite(R_E_Bd).all(axis=(1, 2))
        turn = -_parallel_axes_turn(R_E_Bp, R_E_Bd, ok)
    elif heading == "flexion_axis":
        fit = _flexion_axis_heading(proximal, distal, name, R_E_Bp, R_E_Bd, mask, saturated)
        turn = -fit.turn_rad
    else:
        turn = -joint_centre(proximal, distal, name, (t_p, None, q_E_Bp), (t_d, None, q_E_Bd)).turn_rad
    q_Bd = rotations.quat_from_matrix(np.where(np.isfinite(R_E_Bd), R_E_Bd, np.eye(3)))
    R_E_Bd_turned = rotations.matrix_from_quat(remove_heading_offset(q_Bd, turn))
    R_E_Bd_turned[~np.isfinite(R_E_Bd).all(axis=(1, 2))] = np.nan
    side = side_p
    ang_imu = joints.joint_angles(R_E_Bp, R_E_Bd_turned, joint, side)
    ang_mk = joints.joint_angles(R_G_Bp, R_G_Bd, joint, side)
    if joint == "knee":
        _knee_plausible(name, ang_mk[:, 0], proximal.study.segment, distal.study.segment)
    used = np.isfinite(ang_imu).all(axis=1) & np.isfinite(ang_mk).all(axis=1)
    edge = time[0] + EDGE_S, time[-1] - EDGE_S
    used &= (time >= edge[0]) & (time <= edge[1])
    if used.sum() < 3:
        raise DegenerateInputError(f"trial {name!r}: fewer than 3 samples with joint angles from both "
                                   "the IMUs and the markers; nothing to compare")
    return JointTrial(name, joint, side, heading, time, ang_imu, ang_mk, used, still,
                      float(np.degrees(np.angle(np.exp(-1j * turn)))), saturated)


def compare_joint(proximal, distal, *, joint: str = "knee", heading: str = "markers",
                  offline: bool = False) -> dict[str, JointTrial]:
    """:func:`compare_joint_trial` for every trial of the proximal study, keyed by name."""
    return {n: compare_joint_trial(proximal, distal, n, joint=joint, heading=heading, offline=offline)
            for n in proximal.trial_names}


def compare_session(session, chains: dict, *, heading: str = "markers", offline: bool = False
                    ) -> dict[str, dict[str, JointTrial]]:
    """Every joint of a session (:class:`imubio.study.session.Session`) on every trial: by joint name,
    then trial. ``chains`` holds each sensor's chain result by sensor name. A trial that one
    sensor's chain lacks, or that cannot be compared (no still start, too few samples), is left
    out with a :class:`~imubio.errors.DataQualityWarning` naming the joint, the sensors and the
    trial; the other trials are compared.

    Raises
    ------
    StudyError
        The session lists no joints (a study of one sensor, or sensors without ``[[joints]]``).
    DegenerateInputError
        No trial of a joint could be compared (each trial's reason in the message).
    """
    if not session.joints:
        what = (f"lists the sensors {', '.join(session.sensors)} but no [[joints]]; add a [[joints]] "
                "table naming the joint and its proximal and distal sensors" if session.listed else
                "is a study of one sensor; joint angles need two sensors listed as [[sensors]] and a "
                "[[joints]] between them")
        raise StudyError(f"{session.path}: {what} (docs/sessions.md); notebook 09 compares joints")
    return {j.name: _session_joint(j, chains, heading=heading, offline=offline) for j in session.joints}


def _session_joint(spec, chains: dict, *, heading: str, offline: bool) -> dict[str, JointTrial]:
    """One joint of a session on every trial either sensor has: a trial one sensor lacks, or one
    that cannot be compared (no still start, too few samples), is warned about by name and left
    out, and the other trials are compared; an error only when no trial is left."""
    proximal, distal = chains[spec.proximal], chains[spec.distal]
    names = list(dict.fromkeys([*proximal.trial_names, *distal.trial_names]))
    trials, lost = {}, []
    for name in names:
        lacking = [s for s in (spec.proximal, spec.distal) if name not in chains[s].trial_names]
        if lacking:
            has = spec.distal if lacking[0] == spec.proximal else spec.proximal
            lost.append(f"trial {name!r} has no result from sensor {lacking[0]!r} (only from {has!r})")
            warnings.warn(f"{spec.name}: trial {name!r} has no result from sensor {lacking[0]!r}, only from "
                          f"{has!r}: its {spec.joint} angles are not compared, the other trials' are. Record the "
                          f"trial with both sensors, or see why sensor {lacking[0]!r}'s chain left it out",
                          DataQualityWarning, stacklevel=3)
            continue
        try:
            trials[name] = compare_joint_trial(proximal, distal, name, joint=spec.joint, heading=heading,
                                               offline=offline)
        except DegenerateInputError as err:
            lost.append(str(err))
            warnings.warn(f"{spec.name} (sensors {spec.proximal!r} and {spec.distal!r}): {err}; this trial's "
                          f"{spec.joint} angles are left out, the other trials' are compared",
                          DataQualityWarning, stacklevel=3)
    if not trials:
        raise DegenerateInputError(f"{spec.name}: no trial could be compared: {'; '.join(lost)}")
    return trials
