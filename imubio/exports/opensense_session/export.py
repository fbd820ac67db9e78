"""Writing a session's OpenSense folder (the package's notes): per trial the markers' TRC, the IMUs'
and the markers' orientations and the IK setup, the joints' angles; the calibration pose, the
placer's setup, the model and the manifest."""

from __future__ import annotations

import json
import os
import re
import shutil
import warnings
from pathlib import Path

import numpy as np

from imubio import rotations
from imubio.chains import joint_imu, pipeline
from imubio.errors import DegenerateInputError, ImubioError, StudyError
from imubio.exports.opensense_session.agreement import agreement, warn_disagreement
from imubio.exports.opensense_session.orientations import (
    HEADINGS,
    SessionTrial,
    heading_base,
    session_columns,
    session_orientations,
)
from imubio.exports.opensim_export import MANIFEST
from imubio.exports.opensim_model import MODEL_BODIES, write_session_model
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
from imubio.joints import ANGLE_NAMES
from imubio.study.recordings import load_markers
from imubio.study.session import load_session

__all__ = ["PLACER_SETUP", "CALIBRATION", "MODEL", "PLACED_MODEL", "export_session"]

#: The setup files' names in the folder.
PLACER_SETUP, CALIBRATION, MODEL, PLACED_MODEL = ("imuPlacer_setup.xml", "calibration_orientations.sto",
                                                  "model.osim", "model_calibrated.osim")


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
        warn_disagreement(rec.name, checks)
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
    unknown = sorted(set(pose) - set(MODEL_BODIES))
    if unknown:
        return (f"not written: the bodies {unknown} are not imubio's model's ({', '.join(MODEL_BODIES)}); use a "
                "model of your own with those bodies, its default pose the calibration pose")
    try:  # whether OpenSim is installed (an optional package, ~1 s to import): only here
        import opensim  # noqa: F401
    except ImportError:
        return ("not written (the opensim package is not installed): give a model named model.osim with the "
                f"bodies {sorted(pose)}, ISB axes, its default pose R_opensim_B (docs/opensim.md)")
    write_session_model(path, pose)
    return None
