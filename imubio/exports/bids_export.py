"""``imubio export STUDY --to bids``: a study's trials as a BIDS motion dataset (BIDS 1.10, the
motion datatype of BEP029), for archives and tools that read BIDS.

One subject (``sub-01``), per trial and tracking system a ``_motion.tsv`` with its
``_channels.tsv`` and ``_motion.json``::

    dataset_description.json  README  participants.tsv
    sub-01/sub-01_scans.tsv            (each file, its imubio trial and the measured lag)
    sub-01/motion/sub-01_task-<set>_tracksys-imu_run-<k>_motion.tsv   (+ _channels.tsv, _motion.json)
    sub-01/motion/sub-01_task-<set>_tracksys-omc_run-<k>_motion.tsv

* ``tracksys-imu``: per sensor the calibrated accelerometer (ACCEL, m/s²) and gyro (GYRO, rad/s)
  rotated into its segment frame B by R_B_S, nothing filtered, on the IMU's samples; a LATENCY
  channel gives each sample's time on the optical clock [s] (the measured lag removed).
* ``tracksys-omc``: every marker's position (POS, m, in the lab frame G), each sensor's segment
  orientation from the markers (ORNT, quaternion of R_G_B, ``quat_x … quat_w``), and LATENCY [s].

``<set>`` is ``sitToStand`` or ``trials`` (BIDS labels are letters and digits); ``run-<k>`` numbers
the trials in the study's order and ``sub-01_scans.tsv`` names each one's imubio trial. The folder is
written as ``imubio run`` writes one (:mod:`imubio.files.run_folders`): a work folder swapped in whole, a
manifest of SHA-256s, a lock; the study's own files are never written over.
"""

from __future__ import annotations

import json
import os
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from imubio import __version__, rotations
from imubio.chains import pipeline
from imubio.errors import StudyError
from imubio.files.run_folders import RUN_MANIFEST, Written, check_target, swap_into_place, target_lock, work_folder
from imubio.run.timeseries import imu_table
from imubio.study import Study
from imubio.study.recordings import load_markers
from imubio.study.session import Session, load_session

__all__ = ["export_bids", "BIDS_VERSION"]

BIDS_VERSION = "1.10.0"
_SUBJECT = "01"


def _label(text: str) -> str:
    """A BIDS label: letters and digits only (``sit_to_stand`` → ``sitToStand``)."""
    parts = [p for p in "".join(c if c.isalnum() else " " for c in text).split() if p]
    return parts[0].lower() + "".join(p[:1].upper() + p[1:] for p in parts[1:]) if parts else "x"


def _fmt(table: pd.DataFrame) -> str:
    return table.to_csv(sep="\t", index=False, float_format="%.9g", lineterminator="\n", na_rep="n/a")


def export_bids(study, out_dir: str | os.PathLike, *, chains: dict | None = None,
                progress: bool = False) -> list[Path]:
    """Write the study's (or session's) trials as a BIDS motion dataset into ``out_dir``.

    Parameters
    ----------
    study : path, Study or imubio.study.session.Session
    out_dir : path — a new or empty folder, or an earlier export's
    chains : dict of str → ChainResult, optional — each sensor's chain, by sensor name (run here if not)
    progress : bool — say each file written on stderr

    Returns
    -------
    list of Path — the files written, the manifest last

    Raises
    ------
    RunError
        ``out_dir`` holds files no export wrote, or one it wrote was changed since, or another
        export is writing it.
    StudyError
        The study's own files are in ``out_dir``; the study has no trials.
    """

    session = study if isinstance(study, Session) else load_session(study.path if isinstance(study, Study) else study)
    out = Path(out_dir)
    check_target(out, "export", [f for s in session.studies.values() for f in s.input_files()])
    if not any(s.sit_to_stand for s in session.studies.values()):
        raise StudyError(f"{session.path}: no trials to export ([sit_to_stand] or [trials]); a study of the "
                         "sensor alone has none")
    if chains is None:
        chains = {name: pipeline.run(s) for name, s in session.studies.items()}
    with target_lock(out, "wait for the other export to finish"):
        work = work_folder(out)
        try:
            names = _write(session, chains, work, progress)
            swap_into_place(work, out, "export")
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return [out / n for n in names + [RUN_MANIFEST]]


def _write(session, chains: dict, out: Path, progress: bool) -> list[str]:

    written = Written(out, "export", progress)

    def put(path: Path, text: str) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        written(path)

    first = next(iter(session.studies.values()))
    doc = tomllib.loads(Path(session.path).read_text(encoding="utf-8"))
    task = _label("trials" if "trials" in doc else "sit_to_stand")  # the table the study lists them in
    put(out / "dataset_description.json", json.dumps({
        "Name": str(session.name), "BIDSVersion": BIDS_VERSION, "DatasetType": "raw",
        "GeneratedBy": [{"Name": "imubio", "Version": __version__,
                         "Description": "imubio export --to bids: calibrated IMU in each segment frame, markers"}]},
        indent=2) + "\n")
    put(out / "README", f"{session.name}: exported by imubio {__version__} from {Path(session.path).name}.\n"
                        "IMU channels are calibrated and rotated into each segment frame B (ISB axes); LATENCY "
                        "is each sample's time on the optical clock in seconds.\n")
    put(out / "participants.tsv", f"participant_id\nsub-{_SUBJECT}\n")
    motion = out / f"sub-{_SUBJECT}" / "motion"
    scans = []
    for run, rec in enumerate(first.sit_to_stand, 1):
        stem = f"sub-{_SUBJECT}_task-{task}"
        for tracksys, (table, channels, sidecar) in (("imu", _imu_tables(session, chains, rec.name)),
                                                      ("omc", _omc_tables(session, chains, rec, load_markers))):
            base = f"{stem}_tracksys-{tracksys}_run-{run}"
            put(motion / f"{base}_motion.tsv", table.to_csv(sep="\t", index=False, header=False,
                                                            float_format="%.9g", lineterminator="\n",
                                                            na_rep="n/a"))
            put(motion / f"{base}_channels.tsv", _fmt(channels))
            put(motion / f"{base}_motion.json", json.dumps({"TaskName": task, **sidecar}, indent=2) + "\n")
            scans.append({"filename": f"motion/{base}_motion.tsv", "trial": rec.name,
                          **{f"lag_{_label(n)}": _lag(c, rec.name) if tracksys == "imu" else np.nan
                             for n, c in chains.items()}})
    put(out / f"sub-{_SUBJECT}" / f"sub-{_SUBJECT}_scans.tsv", _fmt(pd.DataFrame(scans)))
    put(out / f"sub-{_SUBJECT}" / f"sub-{_SUBJECT}_scans.json", json.dumps({
        "trial": {"Description": "the trial's name in the imubio study"},
        **{f"lag_{_label(n)}": {"Description": f"sensor {n}'s measured lag behind the optical system, removed "
                                               "from the IMU file's LATENCY channel", "Units": "s"}
           for n in chains}}, indent=2) + "\n")
    put(out / ".bidsignore", f"{RUN_MANIFEST}\n")  # imubio's own record of the files, not BIDS
    return [str(p.relative_to(out)) for p in written]


def _lag(chain, name: str) -> float:
    figures = chain.trial_figures()[name]
    return float(figures["delay_gyro_s"])


def _imu_tables(session, chains: dict, name: str):
    """(samples, channels, sidecar) of every sensor's calibrated IMU in its segment frame."""

    columns, channels, fs, time = {}, [], None, None
    for sensor, chain in chains.items():
        table = imu_table(chain, name)
        point = session.studies[sensor].segment.name
        if time is None:
            time, fs = table["time_s"].to_numpy(), 1.0 / float(np.median(np.diff(table["time_s"])))
            columns["latency"] = time
            channels.append({"name": "latency", "component": "n/a", "type": "LATENCY", "tracked_point": "n/a",
                             "units": "s", "description": "time on the optical clock (the lag removed)"})
        elif len(table) != len(time) or not np.allclose(table["time_s"], time, atol=0.5 / fs):
            table = _on_time(table, time)
        for kind, unit, stem in (("ACCEL", "m/s^2", "acc"), ("GYRO", "rad/s", "gyr")):
            for axis in "xyz":
                col = f"{_label(sensor)}_{stem}_{axis}"
                columns[col] = table[f"{stem}_{axis} [{unit}]"].to_numpy()
                channels.append({"name": col, "component": axis, "type": kind, "tracked_point": point,
                                 "units": unit, "description": f"calibrated, in {point}'s segment frame B (ISB axes)"})
    sidecar = {"SamplingFrequency": round(fs, 6), "TrackingSystemName": "IMU", "MotionChannelCount": len(channels),
               "ACCELChannelCount": 3 * len(chains), "GYROChannelCount": 3 * len(chains), "LATENCYChannelCount": 1,
               "TrackedPointsCount": len(chains), "RecordingDuration": round(float(time[-1] - time[0]), 6)}
    return pd.DataFrame(columns), pd.DataFrame(channels), sidecar


def _on_time(table: pd.DataFrame, time: np.ndarray) -> pd.DataFrame:
    """Another sensor's IMU table on the first sensor's samples (linear; NaN outside its span)."""
    out = {"time_s": time}
    for col in table.columns[1:]:
        out[col] = np.interp(time, table["time_s"], table[col], left=np.nan, right=np.nan)
    return pd.DataFrame(out)


def _omc_tables(session, chains: dict, rec, load_markers):
    """(samples, channels, sidecar): every marker's position in G, each segment's orientation."""
    trial = load_markers(rec)
    time = np.asarray(trial.point_time, float)
    columns = {"latency": time}
    channels = [{"name": "latency", "component": "n/a", "type": "LATENCY", "tracked_point": "n/a", "units": "s",
                 "description": "time on the optical clock"}]
    for k, label in enumerate(trial.point_labels):
        for j, axis in enumerate("xyz"):
            columns[f"{label}_{axis}"] = trial.points[:, k, j]
            channels.append({"name": f"{label}_{axis}", "component": axis, "type": "POS", "tracked_point": label,
                             "units": "m", "description": "in the lab frame G"})
    for sensor, chain in chains.items():
        t_seg, _, R_G_B = chain.segment_pose(rec.name)
        R_G_B = np.asarray(R_G_B, float)
        seen = np.isfinite(R_G_B).all(axis=(1, 2))
        q = np.full((len(R_G_B), 4), np.nan)
        q[seen] = rotations.quat_unwrap(rotations.quat_from_matrix(R_G_B[seen]))  # w, x, y, z, sign-continuous
        q = np.column_stack([np.interp(time, t_seg, q[:, i], left=np.nan, right=np.nan) for i in range(4)])
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        point = session.studies[sensor].segment.name
        for i, comp in zip((1, 2, 3, 0), ("quat_x", "quat_y", "quat_z", "quat_w"), strict=True):
            name = f"{_label(sensor)}_{comp}"
            columns[name] = q[:, i]
            channels.append({"name": name, "component": comp, "type": "ORNT", "tracked_point": point,
                             "units": "n/a", "description": "segment frame B in the lab frame G, from the markers"})
    fs = float(trial.point_rate)
    sidecar = {"SamplingFrequency": fs, "TrackingSystemName": "optical markers", "MotionChannelCount": len(channels),
               "POSChannelCount": 3 * len(trial.point_labels), "ORNTChannelCount": 4 * len(chains),
               "LATENCYChannelCount": 1, "TrackedPointsCount": len(trial.point_labels) + len(chains),
               "RecordingDuration": round(float(time[-1] - time[0]), 6)}
    return pd.DataFrame(columns), pd.DataFrame(channels), sidecar
