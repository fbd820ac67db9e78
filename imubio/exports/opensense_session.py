"""A whole session as one OpenSense folder: every sensor in one file per trial, headings agreed.

``imubio export SESSION --to opensim`` on a study listing ``[[sensors]]`` calls
:func:`export_session`, which writes into one folder (docs/opensim.md):

- per trial ``<trial>.trc`` (the markers, as a one-sensor export writes it),
  ``<trial>_orientations.sto`` — every sensor's segment from its IMU, one column each named
  ``<body>_imu`` after its ``segment.opensim_body`` — and ``<trial>_markers_orientations.sto``,
  the same segments from the markers. All on **one clock**: the optical frames of the trial
  (each IMU orientation, its lag removed, resampled onto them by a quaternion spline);
- ``calibration_orientations.sto``: one row, every sensor's segment averaged over the
  calibration pose, the first trial's still start (:func:`imubio.chains.joint_imu.still_start`);
- ``imuPlacer_setup.xml`` and per trial ``<trial>_imuIK_setup.xml``;
- per joint and trial ``<joint>_<trial>_angles.mot``: the joint's ISB angles from the IMUs and
  from the markers [°] (:func:`imubio.chains.joint_imu.compare_joint_trial`);
- ``model.osim`` when ``opensim`` is installed (:mod:`imubio.exports.opensim_model`), its default pose
  the calibration pose.

**Headings.** Each 6-D filter has a heading of its own. ``heading="markers"`` (the default when
the markers give every segment's frame at the still start) turns each sensor's IMU segment about
the vertical so that over the trial's still start its heading is its markers' (as notebook 09
does for the distal segment): the IMU file is then in the lab's heading, like the TRC and the
markers' file. ``heading="base"`` (no markers needed) turns each joint's distal segment so its
medio-lateral axis is parallel to the proximal one's over the still start (notebook 09's
``parallel_axes``), from the base sensor outwards; the file then has the base filter's heading.

Either way the files' heading is **not** OpenSim's: one turn per file about the vertical,
which puts the base segment's forward direction (up × its medio-lateral axis z_B, horizontal
whether the segment is upright or flexed) along OpenSim's x at the still start, is written
into the setup files' ``sensor_to_opensim_rotations`` (``0 −θ 0``), which both ``IMUPlacer``
and ``IMUInverseKinematicsTool`` apply. OpenSense's own heading correction (``base_imu_label``)
is not used: OpenSim 4.6 applies it in the placer only, never in IK.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imubio import rotations
from imubio.chains import joint_imu
from imubio.chains.orientation import heading_offset, remove_heading_offset
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError, ImubioError, StudyError
from imubio.exports.opensim_export import MANIFEST, R_O_E, _quat
from imubio.files.marker_files import write_trc
from imubio.files.opensim_files import (
    format_rotation,
    opensim_from_lab,
    write_imu_ik_setup,
    write_imu_placer_setup,
    write_mot,
    write_orientations_sto,
)
from imubio.files.run_folders import RUN_MANIFEST, Written, check_target, swap_into_place, target_lock, work_folder

__all__ = ["HEADINGS", "SessionTrial", "session_columns", "heading_base", "session_orientations",
           "export_session"]

#: How the sensors' headings are made to agree (module notes).
HEADINGS = ("markers", "base")
#: The setup files' names in the folder.
PLACER_SETUP, CALIBRATION, MODEL, PLACED_MODEL = ("imuPlacer_setup.xml", "calibration_orientations.sto",
                                                  "model.osim", "model_calibrated.osim")
#: Segment kinds in the order a base is chosen by default (the most proximal first).
_BASE_ORDER = ("pelvis", "thigh", "shank", "foot")


@dataclass(frozen=True)
class SessionTrial:
    """One trial of a session in OpenSim's ground O (y up), every sensor on the optical frames.

    Attributes
    ----------
    name : str
    time : ndarray, shape (N,) — the trial's optical frames [s]
    imu : dict of str → ndarray, shape (N, 4) — ``<body>_imu`` → q_O_B from the IMU, headings
        agreed (module notes); NaN outside the IMU's recording
    markers : dict of str → ndarray, shape (N, 4) — ``<body>_imu`` → q_O_B from the markers
    still : slice — the still start the headings were matched over
    heading_turn_deg : float — θ: the turn about O's y [°] that puts the base segment's forward
        direction along O's x at the still start (the setup files apply −θ)
    """

    name: str
    time: np.ndarray
    imu: dict
    markers: dict
    still: slice
    heading_turn_deg: float


def session_columns(session) -> dict[str, str]:
    """Each sensor's column, ``<body>_imu`` after its ``segment.opensim_body``, by sensor name.

    Raises
    ------
    StudyError
        A sensor's segment has no OpenSim body (a ``cluster`` or ``rigid_body``, which have no
        default), or two sensors are on one body (OpenSense needs one IMU a body).
    """
    columns: dict[str, str] = {}
    for sensor, study in session.studies.items():
        body = study.segment.opensim_body
        if not body:
            raise StudyError(f"{session.path}: sensor {sensor!r} is on a {study.segment.kind!r} segment, which "
                             "has no OpenSim body by default; name the body its IMU is on under "
                             "[sensors.segment] (e.g. opensim_body = \"femur_r\")")
        other = next((s for s, c in columns.items() if c == f"{body}_imu"), None)
        if other is not None:
            raise StudyError(f"{session.path}: sensors {other!r} and {sensor!r} are both on the OpenSim body "
                             f"{body!r}; OpenSense takes one IMU a body: give one of them another "
                             "segment.opensim_body, or export one with --sensor NAME")
        columns[sensor] = f"{body}_imu"
    return columns


def heading_base(session, base: str | None = None) -> str:
    """The sensor whose forward direction is put along OpenSim's x: ``base``, or by default the
    most proximal segment's (pelvis, then thigh, shank, foot; the first listed on a tie).

    Raises
    ------
    StudyError
        ``base`` is not one of the session's sensors.
    """
    if base is not None:
        if base not in session.studies:
            raise StudyError(f"{session.path}: the heading base {base!r} is not a sensor of the study; it lists "
                             f"{', '.join(session.sensors)} (--heading-base NAME)")
        return base
    rank = {kind: k for k, kind in enumerate(_BASE_ORDER)}
    return min(session.sensors, key=lambda s: rank.get(session.studies[s].segment.kind, len(rank)))


def _check_trial(chains: dict, name: str) -> None:
    for sensor, result in chains.items():
        if name not in result.trial_names:
            raise StudyError(f"trial {name!r}: sensor {sensor!r} has no data for it (its chain kept "
                             f"{', '.join(result.trial_names) or 'no trial'}); check that sensor's IMU channels "
                             "and markers in the trial's file, or leave the trial out of the session")


def _imu_on(result, name: str, time: np.ndarray) -> np.ndarray:
    """The segment's IMU orientation R_W_B (filter earth frame W, z up) on ``time`` (N, 3, 3)."""
    t_imu, _, q_W_B = joint_imu._imu_segment_quat(result, name)
    return joint_imu._on_quat(t_imu, q_W_B, time)


def _markers_on(result, name: str, time: np.ndarray, R_W_G: np.ndarray) -> np.ndarray:
    """The segment's marker frame in W (z up, the lab's heading) on ``time`` (N, 3, 3)."""
    t_mk, _, R_G_B = result.segment_pose(name)
    R_G_B = np.asarray(R_G_B, float)
    if len(t_mk) != len(time) or not np.allclose(t_mk, time, atol=1e-9):
        R_G_B = joint_imu._on(t_mk, R_G_B, time)
    return R_W_G @ R_G_B


def _turned(R_W_B: np.ndarray, offset_rad: float) -> np.ndarray:
    """R_W_B turned about W's z (up) by −offset; NaN frames kept NaN."""
    ok = np.isfinite(R_W_B).all(axis=(1, 2))
    out = np.full_like(R_W_B, np.nan)
    out[ok] = rotations.matrix_from_quat(remove_heading_offset(rotations.quat_from_matrix(R_W_B[ok]), offset_rad))
    return out


def _heading_by_markers(imu: dict, markers: dict, still: np.ndarray, name: str) -> dict:
    out = {}
    for sensor, R_W_B in imu.items():
        ok = still & np.isfinite(markers[sensor]).all(axis=(1, 2)) & np.isfinite(R_W_B).all(axis=(1, 2))
        if not ok.any():
            raise DegenerateInputError(f"trial {name!r}: sensor {sensor!r}'s segment has no marker frame in the "
                                       "still start; heading='markers' needs one there: use heading='base'")
        offset = heading_offset(rotations.quat_from_matrix(R_W_B[ok]), rotations.quat_from_matrix(markers[sensor][ok]))
        out[sensor] = _turned(R_W_B, offset)
    return out


def _heading_by_joints(session, imu: dict, still: np.ndarray, base: str, name: str) -> dict:
    """Each joint's distal segment turned so its z is parallel to the proximal's (from the base out)."""
    out = {base: imu[base]}
    pending = list(session.joints)
    while pending:
        joint = next((j for j in pending if (j.proximal in out) != (j.distal in out)), None)
        if joint is None:
            break
        pending.remove(joint)
        known, other = (joint.proximal, joint.distal) if joint.proximal in out else (joint.distal, joint.proximal)
        ok = still & np.isfinite(out[known]).all(axis=(1, 2)) & np.isfinite(imu[other]).all(axis=(1, 2))
        turn = joint_imu._parallel_axes_turn(out[known], imu[other], ok)   # makes other's z parallel to known's
        out[other] = _turned(imu[other], -turn)
    missing = [s for s in imu if s not in out]
    if missing:
        raise StudyError(f"{session.path}: heading='base' matches the headings through [[joints]], and sensor(s) "
                         f"{', '.join(repr(s) for s in missing)} are joined to the base {base!r} by none; list the "
                         "joints between them, or use heading='markers' (trial "
                         f"{name!r})")
    return out


def _forward_heading_rad(R_O_B: np.ndarray) -> float:
    """θ: the angle about O's y from O's x to the segment's forward direction up × z_B (mean of the rows)."""
    z = R_O_B[:, :, 2]
    forward = np.cross([0.0, 1.0, 0.0], z)
    ok = np.isfinite(forward).all(axis=1) & (np.hypot(forward[:, 0], forward[:, 2]) > 0.5)
    if not ok.any():
        raise DegenerateInputError("the base segment's medio-lateral axis is near vertical at the still start; "
                                   "its forward direction is unknown: choose another --heading-base")
    # a turn by +θ about y takes x = (1, 0, 0) to (cos θ, 0, −sin θ)
    return float(np.angle(np.mean(np.exp(1j * np.arctan2(-forward[ok, 2], forward[ok, 0])))))


def session_orientations(session, chains: dict, name: str, R_O_G: np.ndarray, *, heading: str = "markers",
                         base: str | None = None) -> SessionTrial:
    """Every sensor's segment in O for trial ``name``, from the IMUs (headings agreed) and the markers.

    Parameters
    ----------
    session : imubio.study.session.Session
    chains : dict of str → imubio.contract.ChainResult
        Each sensor's chain, by sensor name.
    name : str
        A trial of the session.
    R_O_G : ndarray, shape (3, 3)
        Lab frame G to OpenSim's ground O (:func:`imubio.files.opensim_files.opensim_from_lab`).
    heading : {"markers", "base"}
        How the headings are made to agree (module notes).
    base : str, optional
        The heading base (:func:`heading_base`).

    Raises
    ------
    StudyError
        A sensor has no data for the trial, or (``"base"``) is joined to the base by no joint.
    DegenerateInputError
        No still start (the headings need one), or no marker frame in it (``"markers"``).
    """
    if heading not in HEADINGS:
        raise StudyError(f"heading is {heading!r}; expected one of {', '.join(HEADINGS)}")
    _check_trial(chains, name)
    columns, base = session_columns(session), heading_base(session, base)
    time, _, _ = chains[base].segment_pose(name)
    time = np.asarray(time, float)
    R_W_G = R_O_E.T @ np.asarray(R_O_G, float)
    imu = {s: _imu_on(r, name, time) for s, r in chains.items()}
    markers = {s: _markers_on(r, name, time, R_W_G) for s, r in chains.items()}
    # the still start from every gyro, not from the filters (their start-up transient reads tens of °/s)
    rates = np.column_stack([joint_imu._gyro_rate_dps(r, name, time) for r in chains.values()])
    still = joint_imu.still_start(time, rates, name)
    mask = np.zeros(len(time), bool)
    mask[still] = True
    if heading == "markers":
        imu = _heading_by_markers(imu, markers, mask, name)
    else:
        imu = _heading_by_joints(session, imu, mask, base, name)
    R_O_B_imu = {s: R_O_E @ R for s, R in imu.items()}
    theta = _forward_heading_rad(R_O_B_imu[base][still])
    return SessionTrial(name, time, {columns[s]: _quat(R) for s, R in R_O_B_imu.items()},
                        {columns[s]: _quat(np.asarray(R_O_G) @ (R_W_G.T @ R)) for s, R in markers.items()},
                        still, float(np.degrees(theta)))


#: IMU and markers may disagree on a segment's orientation by this much [°] before the export warns:
#: 10× the twin's worst (0.5°), far below what a wrong quaternion convention or mounting gives (tens).
AGREEMENT_WARN_DEG = 5.0


def agreement(trial: SessionTrial, heading: str) -> dict:
    """Per column: how far the IMU's segment orientation is from the markers' [°], at the still start
    (the calibration rows) and over the trial (RMS): the tilt (the vertical seen in B, which no heading
    changes) and, with ``heading = "markers"``, the whole rotation. OpenSense would take a large one
    for motion (opensim-core #3264)."""
    out = {}
    up = np.array([0.0, 1.0, 0.0])  # O's vertical
    for column, q_imu in trial.imu.items():
        R_imu, R_mk = rotations.matrix_from_quat(q_imu), rotations.matrix_from_quat(trial.markers[column])
        v_imu, v_mk = np.einsum("nji,j->ni", R_imu, up), np.einsum("nji,j->ni", R_mk, up)
        tilt = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", v_imu, v_mk), -1.0, 1.0)))
        entry = {"tilt_still_deg": _nan_mean(tilt[trial.still]), "tilt_rms_deg": _nan_rms(tilt)}
        if heading == "markers":
            whole = np.degrees(rotations.rotation_angle(np.einsum("nji,njk->nik", R_mk, R_imu)))
            entry.update(angle_still_deg=_nan_mean(whole[trial.still]), angle_rms_deg=_nan_rms(whole))
        out[column] = {k: round(v, 4) for k, v in entry.items()}
    return out


def _nan_mean(x: np.ndarray) -> float:
    return float(np.nanmean(x)) if np.isfinite(x).any() else float("nan")


def _nan_rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(x ** 2))) if np.isfinite(x).any() else float("nan")


def _warn_disagreement(name: str, checks: dict) -> None:
    for column, entry in checks.items():
        worst = max(v for k, v in entry.items() if np.isfinite(v))
        if worst > AGREEMENT_WARN_DEG:
            warnings.warn(f"trial {name!r}, {column}: the IMU's segment orientation is {worst:.1f}° from the "
                          f"markers' ({', '.join(f'{k} {v:g}' for k, v in entry.items())}; more than "
                          f"{AGREEMENT_WARN_DEG:g}°): OpenSense's IK would follow it. Check that sensor's R_B_S "
                          "(its poses or motion), its channels' axes, the segment's landmarks, and whether its "
                          "gyro clipped in this trial (a drift over the trial, not at its still start), before IK",
                          DegenerateGeometryWarning, stacklevel=3)


def _mean_quat(q: np.ndarray) -> np.ndarray:
    """The chordal mean of sign-continuous unit quaternions (K, 4) → (4,)."""
    q = q[np.isfinite(q).all(axis=1)]
    q = q * np.sign(q @ q[0])[:, None]
    m = q.sum(axis=0)
    return m / np.linalg.norm(m)


def _turn_y(theta_rad: float) -> np.ndarray:
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _ik_range(trial: SessionTrial) -> tuple[float, float]:
    """The first and last frame where every sensor's IMU orientation is known [s]."""
    ok = np.all([np.isfinite(q).all(axis=1) for q in trial.imu.values()], axis=0)
    if not ok.any():
        raise DegenerateInputError(f"trial {trial.name!r}: no frame where every sensor's IMU orientation is known")
    return float(trial.time[ok][0]), float(trial.time[ok][-1])


def _joint_angles(session, chains: dict, name: str, heading: str) -> dict:
    """Each joint's :class:`imubio.chains.joint_imu.JointTrial` of trial ``name``, by joint name."""
    mode = "markers" if heading == "markers" else "parallel_axes"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # the chain's and the knee's warnings are imubio run's to report
        return {j.name: joint_imu.compare_joint_trial(chains[j.proximal], chains[j.distal], name, joint=j.joint,
                                                      heading=mode) for j in session.joints}


def _default_heading(session, chains: dict) -> str:
    """``"markers"`` when every sensor's segment has marker frames in the first trial, else ``"base"``."""
    first = next(iter(chains.values())).trial_names[0]
    for result in chains.values():
        try:
            _, _, R_G_B = result.segment_pose(first)
        except ImubioError:
            return "base"
        if not np.isfinite(np.asarray(R_G_B, float)).all(axis=(1, 2)).any():
            return "base"
    return "markers"


def export_session(session, out_dir: str | os.PathLike, *, chains: dict | None = None, heading: str | None = None,
                   base: str | None = None, progress: bool = False) -> list[Path]:
    """Write a session's trials as one OpenSense folder (module notes).

    Parameters
    ----------
    session : imubio.study.session.Session or path
        The session (or its study file).
    out_dir : path
        A new or empty folder, or an earlier export's (as :func:`imubio.exports.opensim_export.export_opensim`).
    chains : dict of str → ChainResult, optional
        Each sensor's chain (``pipeline.run`` on ``session.study(name)``); run here when not given.
    heading : {"markers", "base"}, optional
        Default: ``"markers"`` when the markers give every segment, else ``"base"``.
    base : str, optional
        The heading base sensor (:func:`heading_base`).
    progress : bool
        Say each file written on stderr.

    Returns
    -------
    list of Path
        The files written, the manifests last.

    Raises
    ------
    StudyError
        A sensor without an OpenSim body, two on one body, a heading base not in the session, a
        trial one sensor has no data for, or the session's own files in DIR.
    RunError
        DIR holds files an earlier export did not write, or one it wrote was changed (named).
    """
    from imubio.chains import pipeline
    from imubio.study.session import load_session

    if not hasattr(session, "studies"):
        session = load_session(session)
    columns = session_columns(session)
    base = heading_base(session, base)
    out = Path(out_dir)
    check_target(out, "export", [f for s in session.studies.values() for f in s.input_files()])
    if chains is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            chains = {}
            for name, study in session.studies.items():
                try:
                    chains[name] = pipeline.run(study)
                except ImubioError as err:
                    raise type(err)(f"sensor {name!r}: {err}") from None
    heading = heading or _default_heading(session, chains)
    if heading not in HEADINGS:
        raise StudyError(f"heading is {heading!r}; expected one of {', '.join(HEADINGS)}")
    result = chains[base]
    up_G = result.up_G
    R_O_G = opensim_from_lab(up_G)
    with target_lock(out, "wait for the other export to finish"):
        work = work_folder(out)
        try:
            names = _write_session(session, chains, work, columns, R_O_G, up_G, heading, base, progress)
            swap_into_place(work, out, "export")
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return [out / name for name in names + [RUN_MANIFEST]]


def _write_session(session, chains, out: Path, columns: dict, R_O_G, up_G, heading: str, base: str,
                   progress: bool) -> list[str]:
    """Every file of the session's export into ``out`` (the work folder); returns their names."""
    from imubio.study.recordings import load_markers

    written = say = Written(out, "export", progress)

    frame_note = (f"ground O of OpenSim (y up) from the lab frame G: p_O = R_O_G p_G, R_O_G = "
                  f"{format_rotation(R_O_G)} (up_G = {np.round(np.asarray(up_G, float), 9).tolist()})")
    common = {"imubio_frame": "each body's segment frame B (ISB: x anterior, y proximal, z right = the OpenSim "
                              "body's axes) in " + frame_note + "; the heading is turned into OpenSim's by the "
                              "setup files' sensor_to_opensim_rotations",
              "imubio_units": "time s (the optical clock); quaternions unit, scalar first w,x,y,z (Hamilton)",
              "imubio_study": Path(session.path).name}
    how = {"markers": "each sensor's heading matched to its markers' over the still start (the lab's heading)",
           "base": f"each joint's distal segment turned so its z is parallel to the proximal's over the still "
                   f"start, from {base!r} out (the base filter's heading)"}[heading]
    trials, record = {}, {}
    records = session.study(base).sit_to_stand
    for rec in records:
        trial = session_orientations(session, chains, rec.name, R_O_G, heading=heading, base=base)
        trials[rec.name] = trial
        say(write_trc(out / f"{rec.name}.trc", load_markers(rec), R_O_G=R_O_G, units="mm",
                      comment=f"imubio export of {rec.name}: mm, {frame_note}; time on the optical clock"))
        imu_file = out / f"{rec.name}_orientations.sto"
        say(write_orientations_sto(imu_file, trial.time, trial.imu, rate_hz=_rate(trial.time), header={
            **common, "imubio_source": "IMUs: VQF 6-D on each calibrated IMU, carried by its R_B_S into B, on the "
                                       "optical frames (lag removed, quaternion spline); headings: " + how}))
        say(write_orientations_sto(out / f"{rec.name}_markers_orientations.sto", trial.time, trial.markers,
                                   rate_hz=_rate(trial.time), header={
            **common, "imubio_source": "markers: each segment frame B from its cluster (low-passed), "
                                       "R_O_B = R_O_G R_G_B; nan where unknown"}))
        start, stop = _ik_range(trial)
        say(write_imu_ik_setup(out / f"{rec.name}_imuIK_setup.xml", model_file=PLACED_MODEL,
                               orientations_file=imu_file.name, results_directory="ik",
                               sensor_to_opensim_rad=(0.0, -np.radians(trial.heading_turn_deg), 0.0),
                               time_range_s=(start, stop)))
        checks = agreement(trial, heading)
        _warn_disagreement(rec.name, checks)
        record[rec.name] = {"heading_turn_deg": round(trial.heading_turn_deg, 6),
                            "imu_vs_markers_deg": checks,
                            "still_start_s": [round(float(trial.time[trial.still][0]), 6),
                                              round(float(trial.time[trial.still][-1]), 6)],
                            "ik_time_range_s": [round(start, 6), round(stop, 6)]}
        angles = _joint_angles(session, chains, rec.name, heading) if session.joints else {}
        for joint, jt in angles.items():
            say(_write_joint_mot(out, joint, jt, Path(session.path).name))
    calibration = trials[records[0].name]
    cal_q = {c: _mean_quat(q[calibration.still])[None, :] for c, q in calibration.imu.items()}
    say(write_orientations_sto(out / CALIBRATION, [0.0], cal_q, rate_hz=1.0, header={
        **common, "imubio_source": f"the calibration pose: every IMU segment averaged over the still start of "
                                   f"{calibration.name!r} (its _orientations.sto's frame); the model's default pose "
                                   "must be this pose (model.osim's is)"}))
    theta = np.radians(calibration.heading_turn_deg)
    say(write_imu_placer_setup(out / PLACER_SETUP, model_file=MODEL, calibration_file=CALIBRATION,
                               sensor_to_opensim_rad=(0.0, -theta, 0.0), output_model_file=PLACED_MODEL))
    pose = {c[:-len("_imu")]: _turn_y(-theta) @ rotations.matrix_from_quat(q[0]) for c, q in cal_q.items()}
    model_note = _write_model(out / MODEL, pose)
    if model_note is None:
        say(out / MODEL)
    manifest = {"written_by": "imubio export --to opensim", "study": Path(session.path).name,
                "files": [p.name for p in written], "R_O_G": np.asarray(R_O_G).tolist(),
                "up_G": np.asarray(up_G, float).tolist(), "columns": dict(columns), "heading": heading,
                "heading_base": base, "heading_carried_by": "sensor_to_opensim_rotations = (0, -heading_turn, 0) "
                "of each setup file; the .sto files are in the lab's heading (markers) or the base filter's (base)",
                "calibration": {"trial": calibration.name, "still_start_s": record[calibration.name]["still_start_s"],
                                "R_opensim_B": {b: np.round(R, 9).tolist() for b, R in pose.items()}},
                "model": model_note or MODEL, "trials": record, "trc_units": "mm", "ground": "OpenSim y up"}
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return [p.name for p in written] + [MANIFEST]


def _rate(time: np.ndarray) -> float:
    return float(1.0 / np.median(np.diff(time))) if len(time) > 1 else 1.0


def _write_joint_mot(out: Path, joint: str, trial, study_name: str) -> Path:
    """``<joint>_<trial>_angles.mot``: the joint's angles from the IMUs and the markers [°]."""
    from imubio.joints import ANGLE_NAMES

    stem = re.sub(r"[^A-Za-z0-9_-]+", "_", joint)
    columns = {}
    for source, values in (("imu", trial.angles_imu), ("markers", trial.angles_markers)):
        for k, angle in enumerate(ANGLE_NAMES[trial.joint]):
            columns[f"{trial.joint}_{angle}_{source}"] = values[:, k]
    return write_mot(out / f"{stem}_{trial.name}_angles.mot", trial.time, columns, header={
        "imubio_units": "time s (the optical clock); angles deg (ISB JCS, clinical signs: docs/joint_angles.md)",
        "imubio_source": f"{joint}: from the IMUs (heading {trial.heading}) and from the markers",
        "imubio_study": study_name})


def _write_model(path: Path, pose: dict) -> str | None:
    """``model.osim`` in the calibration pose; None when written, else why not (a note for the manifest)."""
    from imubio.exports.opensim_model import MODEL_BODIES, write_session_model

    unknown = sorted(set(pose) - set(MODEL_BODIES))
    if unknown:
        return (f"not written: the bodies {unknown} are not imubio's model's ({', '.join(MODEL_BODIES)}); use a "
                "model of your own with those bodies, its default pose the calibration pose")
    try:
        import opensim  # noqa: F401
    except ImportError:
        return ("not written (the opensim package is not installed): give a model named model.osim with the "
                f"bodies {sorted(pose)}, ISB axes, its default pose R_opensim_B (docs/opensim.md)")
    write_session_model(path, pose)
    return None
