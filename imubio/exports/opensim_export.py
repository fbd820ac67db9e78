"""A study's trials as OpenSim's input: markers (TRC) and OpenSense orientation files.

``python -m imubio export STUDY --out DIR --to opensim`` calls :func:`export_opensim`,
which writes per trial ``<trial>``:

- ``<trial>.trc`` — every marker, in mm, in OpenSim's ground O (y up): ``p_O = R_O_G @ p_G``.
- ``<trial>_orientations.sto`` — each sensor's **segment** orientation from the IMU
  alone: the calibrated IMU through the outlook's filter (VQF, 6-D:
  :func:`imubio.chains.orientation.outlook_trial`) gives ``R_E_S`` (E: the filter's earth frame, z
  up; docs/frames.md); R_B_S (static poses or motion) carries it into the segment,
  ``R_O_B = R_O_E R_E_S R_B_Sᵀ``, with E's z axis (gravity) taken onto O's y axis. Its
  heading is the filter's own (a 6-D filter cannot know it) and drifts; times are the IMU's
  samples on the optical clock (the measured lag removed).
- ``<trial>_markers_orientations.sto`` — the same segments' orientation from the
  markers (the "marker IMU"), ``R_O_B = R_O_G R_G_B``, at the marker rate, so the same
  OpenSense tools run on both.

and once ``neutral_orientations.sto``: every sensor at identity. The columns are
segment frames B (ISB axes: x anterior, y proximal, z right), which are OpenSim's body
axes, so in the model's default pose each ``<body>_imu`` frame coincides with its body:
``IMUPlacer`` on this file places each sensor there (with ``sensor_to_opensim_rotations``
zero, as every file here is already in O). ``opensim_export.json`` lists what was written,
``R_O_G`` and the columns. One column per sensor, ``<body>_imu`` after the study's
``segment.opensim_body`` (default ``femur_r`` / ``femur_l`` for a thigh): more sensors add
columns. See ``docs/opensim.md``.

The export is written as a run is (:mod:`imubio.files.run_folders`): into a work folder beside DIR,
swapped into place when complete (Ctrl-C leaves an earlier export whole), with
``imubio_manifest.json`` holding each file's SHA-256. DIR must be new, empty, or an earlier
export unchanged since: a file edited or added there is named and the export refused, and two
exports into one folder at once are refused by a lock. No file of the study may be in DIR.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imubio import rotations
from imubio.chains import pipeline
from imubio.chains.orientation import orientation_vqf
from imubio.errors import StudyError
from imubio.files.marker_files import write_trc
from imubio.files.opensim_files import format_rotation, opensim_from_lab, write_orientations_sto
from imubio.files.run_folders import RUN_MANIFEST, Written, check_target, swap_into_place, target_lock, work_folder
from imubio.study import Study, load_study
from imubio.study.recordings import load_markers

__all__ = ["SegmentOrientations", "segment_orientations", "export_opensim", "MANIFEST"]

#: The file an export leaves in its folder; an earlier export is recognised by it.
MANIFEST = "opensim_export.json"
#: Rotation taking a z-up earth frame (a filter's E, docs/frames.md) onto OpenSim's y-up ground.
R_O_E = opensim_from_lab([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class SegmentOrientations:
    """One trial's segment orientations in OpenSim's ground O, from the IMU and the markers.

    Attributes
    ----------
    name : str
    time_imu : ndarray, shape (N,) — IMU samples on the optical clock [s]
    rate_imu : float — IMU rate [Hz]
    imu : dict of str → ndarray, shape (N, 4) — ``<body>_imu`` → q_O_B from the IMU alone
    time_markers : ndarray, shape (K,) — marker frames [s]
    rate_markers : float — marker rate [Hz]
    markers : dict of str → ndarray, shape (K, 4) — ``<body>_imu`` → q_O_B from the markers
        (NaN where the segment frame is unknown)
    """

    name: str
    time_imu: np.ndarray
    rate_imu: float
    imu: dict
    time_markers: np.ndarray
    rate_markers: float
    markers: dict


def _column(study: Study) -> str:
    body = study.segment.opensim_body
    if not body:
        raise StudyError(f"{study.path}: segment.opensim_body is not set and a {study.segment.kind!r} "
                         "segment has no default; name the OpenSim body the sensor is on "
                         "(e.g. opensim_body = \"femur_r\") under [segment]")
    return f"{body}_imu"


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of rotation matrices, sign-continuous, NaN kept."""
    R = np.asarray(R, float)
    out = np.full((len(R), 4), np.nan)
    ok = np.isfinite(R).all(axis=(1, 2))
    if ok.any():
        out[ok] = rotations.quat_unwrap(rotations.quat_from_matrix(R[ok]))
    return out


def segment_orientations(result, name: str, R_O_G: np.ndarray) -> SegmentOrientations:
    """The segment's orientation in O for trial ``name``, from the IMU and from the markers.

    Parameters
    ----------
    result : imubio.contract.ChainResult
        The chain on the study (``pipeline.run``, either chain): R_B_S, the lag, the
        optical segment orientation and the calibrated IMU of each trial.
    name : str
        A trial of the study.
    R_O_G : ndarray, shape (3, 3)
        Lab frame to OpenSim's ground (:func:`imubio.files.opensim_files.opensim_from_lab`).
    """

    column = _column(result.study)
    # the outlook's filter (VQF, 6-D) on the calibrated IMU, carried into B by R_B_S
    time_imu, rate_imu, omega_S, f_S = result.imu_in_si(name)
    R_E_S = rotations.matrix_from_quat(orientation_vqf(omega_S, f_S, rate_imu))
    R_B_S = result.R_B_S_of(name)
    time_mk, rate_mk, R_G_B = result.segment_pose(name)
    q_imu = _quat(R_O_E @ R_E_S @ np.asarray(R_B_S).T)
    q_mk = _quat(np.asarray(R_O_G) @ R_G_B)
    return SegmentOrientations(name, np.asarray(time_imu, float), float(rate_imu), {column: q_imu},
                               np.asarray(time_mk, float), float(rate_mk), {column: q_mk})


def export_opensim(study: Study | str | os.PathLike, out_dir: str | os.PathLike, *, result=None,
                   progress: bool = False) -> list[Path]:
    """Write every trial's markers (TRC) and segment orientations (OpenSense .sto) into DIR.

    Parameters
    ----------
    study : Study or path
        The study (or its TOML file).
    out_dir : path
        A new or empty folder, or an earlier export's.
    result : pipeline.StudyResult, optional
        The chain already run on ``study`` (``pipeline.run``); run here when not given.
    progress : bool
        Say each file written on stderr.

    Returns
    -------
    list of Path
        The files written, the manifests last (``opensim_export.json``, ``imubio_manifest.json``).

    Raises
    ------
    RunError
        DIR holds files that are not an earlier export's, or one it wrote was changed since
        (named), or another export is writing DIR.
    StudyError
        The study's own files are in DIR; the segment has no OpenSim body (``segment.opensim_body``).
    """

    study = study if isinstance(study, Study) else load_study(study)
    column = _column(study)
    out = Path(out_dir)
    check_target(out, "export", study.input_files())  # refused before the chain runs, and again at the swap
    if result is None:
        result = pipeline.run(study)
    # The lab's measured vertical when the static poses give one, else the study's lab_up.
    up_G = result.up_G
    R_O_G = opensim_from_lab(up_G)
    rot = format_rotation(R_O_G)
    frame_note = (f"ground O of OpenSim (y up) from the lab frame G: p_O = R_O_G p_G, R_O_G = {rot} "
                  f"(up_G = {np.round(np.asarray(up_G, float), 9).tolist()})")
    with target_lock(out, "wait for the other export to finish"):
        work = work_folder(out)
        try:
            names = _write_export(study, result, work, column, R_O_G, up_G, frame_note, progress)
            swap_into_place(work, out, "export")   # an earlier export stays whole until this rename
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return [out / name for name in names + [RUN_MANIFEST]]


def _write_export(study: Study, result, out: Path, column: str, R_O_G, up_G, frame_note: str,
                  progress: bool) -> list[str]:
    """Every file of the export into ``out`` (the work folder); returns their names."""

    written = say = Written(out, "export", progress)

    common = {"imubio_frame": "orientation of each body's segment frame B (ISB: x anterior, y proximal, "
                              "z right = the OpenSim body's axes) in " + frame_note,
              "imubio_units": "time s; quaternions unit, scalar first w,x,y,z (Hamilton)",
              "imubio_study": Path(study.path).name}
    for rec in study.sit_to_stand:
        trial = load_markers(rec)
        say(write_trc(out / f"{rec.name}.trc", trial, R_O_G=R_O_G, units="mm",
                      comment=f"imubio export of {rec.name}: mm, {frame_note}; time on the optical clock"))
        seg = segment_orientations(result, rec.name, R_O_G)
        say(write_orientations_sto(
            out / f"{rec.name}_orientations.sto", seg.time_imu, seg.imu, rate_hz=seg.rate_imu,
            header={**common, "imubio_source": "IMU alone: VQF 6-D on the calibrated IMU, R_E_S carried by "
                                                "R_B_S into B, filter's z (gravity) onto O's y; heading "
                                                "the filter's own (drifts); IMU samples on the optical "
                                                "clock (lag removed)"}))
        say(write_orientations_sto(
            out / f"{rec.name}_markers_orientations.sto", seg.time_markers, seg.markers,
            rate_hz=seg.rate_markers,
            header={**common, "imubio_source": "markers: the segment frame B from the marker cluster "
                                                "(low-passed), R_O_B = R_O_G R_G_B; nan where unknown"}))
    say(write_orientations_sto(
        out / "neutral_orientations.sto", [0.0], {column: np.array([[1.0, 0.0, 0.0, 0.0]])}, rate_hz=1.0,
        header={"imubio_source": "every sensor at identity: the segment frames B are the bodies' frames "
                                 "in the model's default pose (for IMUPlacer, sensor_to_opensim_rotations 0)"}))
    manifest = {"written_by": "imubio export --to opensim", "study": Path(study.path).name,
                "files": [p.name for p in written], "R_O_G": R_O_G.tolist(),
                "up_G": np.asarray(up_G, float).tolist(), "columns": [column],
                "trc_units": "mm", "ground": "OpenSim y up"}
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return [p.name for p in written] + [MANIFEST]
