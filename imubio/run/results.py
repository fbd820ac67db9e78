"""A study's results in machine-readable form: ``results.json`` and a tidy per-trial table.

``results.json`` holds what a later analysis needs, with the unit in every key name,
and is byte-identical on a rerun: no times, no absolute paths (paths in warnings are
made relative to the study's folder), floats written at 6 significant digits, keys in
a fixed order. Frames (docs/frames.md):

* S — the sensor frame as the suite defines it: x along the accelerometer's x
  sensitive axis, y in the plane of its x and y axes, z = x × y. Both sensitivity
  matrices are stated in S.
* B — the body segment's frame built from the study's markers (ISB), origin at its COM.
* G — the optical lab frame.

``R_B_S`` maps S coordinates into B (``v_B = R_B_S @ v_S``). Per trial and pooled:
RMSE [°/s] and Pearson r of the gyro's ω_B against the markers', RMSE [m/s²] and r of
the IMU's specific force at the COM against the markers', over the samples that enter
the metrics (saturated stretches and their guard band left out), all three axes together.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from imubio.chains import pipeline
from imubio.chains.joint_imu import joint_figures
from imubio.chains.unit import calibration_figures, write_session_calibration
from imubio.comparison import MIN_MOVEMENT_COVERAGE, covering
from imubio.contract import TRIAL_KEYS, ChainResult
from imubio.run import reproducibility

FORMAT = "imubio results"
#: 3: a study of several sensors (``[[sensors]]``, :mod:`imubio.study.session`) has ``sensors`` (each
#: sensor's document, as a one-sensor study's) and ``joints``; a one-sensor study's document
#: keeps every key of version 2.
#: 2: ``format_version`` and ``alignment`` in every document, :data:`TRIAL_KEYS` in every
#: trial of either chain (1: the static-pose chain's keys only, motion trials apart).
FORMAT_VERSION = 3
#: Study-level figures repeated on each row of :func:`trials_table`, where a study has them.
STUDY_COLUMNS = ("delay_accel_s", "marker_cutoff_hz", "R_B_S_predicted_error_deg")
FRAMES = {
    "S": "sensor frame: x along the accelerometer's x sensitive axis, y in the plane of its "
         "x and y axes, z = x × y",
    "B": "body segment frame built from the study's markers (ISB), origin at the segment COM",
    "G": "optical lab frame",
    "R_B_S": "maps S coordinates into B: v_B = R_B_S @ v_S",
}
#: Significant digits of every float in results.json and the tables: where rounding on another
#: CPU cannot reach (imubio.run.reproducibility, docs/testing.md).
DIGITS = reproducibility.DIGITS


def run_pipeline(study, progress: bool = False) -> ChainResult:
    """``pipeline.run`` with its warnings kept in the result only (not printed again)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pipeline.run(study, progress=progress)


def characterisation_results(study, folder: str | Path | None = None) -> dict:
    """The ``results.json`` content of a characterisation-only study (a sensor alone, 01).

    Keys: ``format``, ``format_version``, ``alignment`` (None: no chain ran), ``study``,
    ``study_file``, ``frames`` (S only), ``imu_units``,
    ``sensor`` (as :func:`study_results`), ``summary`` (per axis, :meth:`SensorCalibration.summary`),
    ``rests``, ``turns`` (sample ranges), ``trials`` (empty), ``warnings`` and, when
    ``folder`` is given, ``calibration_files``: ``calibration.json`` and
    ``calibration_imucal.json`` written there (:func:`imubio.chains.unit.write_session_calibration`).
    """

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cal = pipeline.characterise_sensor(study)
    doc = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "alignment": None,  # no chain ran: the sensor alone
        "study": study.name,
        "study_file": Path(study.path).name,
        "frames": {"S": FRAMES["S"]},
        "imu_units": study.imu.units,
        "sensor": calibration_figures(cal, study.imu.units),
        "summary": {k: v.to_numpy() for k, v in cal.summary(study.imu.accel_units, study.imu.gyro_units).items()},
        "rests": [[r.start, r.stop, lab] for r, lab in zip(cal.rests, cal.pose_labels, strict=True)],
        "turns": [[t.start, t.stop] for t in cal.turns],
        "trials": {},
        "warnings": [relative_text(str(w.message), Path(study.path).parent) for w in caught],
    }
    if folder is not None:

        paths = write_session_calibration(study, folder, cal)
        doc["calibration_files"] = [p.name for p in paths]
    return doc


def relative_text(text: str, folder: Path) -> str:
    """``text`` with the study folder's path prefix removed (results.json holds no absolute path)."""
    for prefix in (str(folder.resolve()) + "/", str(folder) + "/"):
        text = text.replace(prefix, "")
    return text


def study_results(result: ChainResult, *, movement_coverage: bool = True) -> dict:
    """The ``results.json`` content of either chain's result (module notes for the frames).

    Every document has ``format``, ``format_version``, ``alignment`` (``"static_poses"`` or
    ``"motion"``: which chain ran), ``study``, ``study_file`` (its name only), ``frames``,
    ``imu_units``, the chain's study-level figures (``ChainResult.study_figures``),
    ``trials`` by name (``ChainResult.trial_figures``: every trial has
    :data:`imubio.contract.TRIAL_KEYS`) and ``warnings`` (text; ``imubio run`` adds
    ``notebook_warnings`` by notebook).

    The static-pose chain adds ``sensor`` (``accel_zero_V`` (3), ``accel_K_V_per_mps2`` (3×3),
    ``gyro_zero_V`` (3), ``gyro_K_V_per_radps`` (3×3), ``gyro_G_V_per_mps2`` (3×3)), ``R_B_S``
    (3×3), ``R_B_S_predicted_error_deg``, ``lab_up_G``, ``lab_vertical``, ``delay_gyro_s``,
    ``delay_accel_s``, ``lever_arm_B_m``, ``lever_arm_source``, ``marker_cutoff_hz``,
    ``pooled`` (the four metrics over all trials), and with ground truth ``truth_errors``
    (every goal's figure of merit, :func:`imubio.chains.validation.goal_figures`) and ``goals``;
    per trial the four metrics, saturated and excluded samples, per-axis RMSE and peaks.
    The chain aligned from motion adds ``notes`` (the steps skipped and what stood in);
    per trial ``R_B_S`` (3×3), ``lag_s``, ``lag_magnitude_s``, ``R_B_S_predicted_error_deg``,
    ``R_B_S_split_halves_deg``, ``gyro_bias_S_rad_s`` (3), ``lowpass_cutoff_hz`` and
    ``stages`` (as shipped, aligned, bias removed, low-pass: RMSE per axis and of |ω|
    [°/s], r, samples); its headline figures are the low-pass stage's.

    With ``movement_coverage`` (the static-pose chain; on by default, as ``imubio run`` writes it),
    each trial also carries ``movement_coverage`` (the fraction of its movement its metrics cover),
    ``warnings`` name each trial below :data:`imubio.comparison.MIN_MOVEMENT_COVERAGE`, and
    ``pooled`` is over the other trials (``pooled["trials"]`` lists them); ``movement_coverage=False``
    pools every trial, as before issue 28.

    Examples
    --------
    >>> from imubio.study import load_study
    >>> doc = study_results(run_pipeline(load_study()))
    >>> doc["alignment"], list(doc["trials"]) == [r.name for r in load_study().sit_to_stand]
    ('static_poses', True)
    >>> bool(doc["pooled"]["omega_B_r"] > 0.999), len(doc["sensor"]["accel_K_V_per_mps2"])
    (True, 3)
    """
    study = result.study
    path = getattr(study, "path", None)
    folder = Path(path).parent if path else Path.cwd()
    doc = {"format": FORMAT, "format_version": FORMAT_VERSION, "alignment": result.alignment,
           "study": study.name, "study_file": Path(path).name if path else None,
           "frames": FRAMES, "imu_units": study.imu.units, **result.study_figures(),
           "trials": result.trial_figures(),
           "warnings": [relative_text(w, folder) for w in result.warnings]}
    if movement_coverage and result.movement_coverage() is not None:
        _add_movement_coverage(result, doc)
    return doc


def _add_movement_coverage(result, doc: dict) -> None:
    """Each trial's movement coverage, a warning for each below the floor, and the pooled
    metrics over the trials that cover enough (``study_results(movement_coverage=True)``)."""

    for name, c in result.comparisons.items():
        doc["trials"][name]["movement_coverage"] = c.movement_coverage
        text = c.coverage_warning()
        if text is not None:
            doc["warnings"].append(text)
    kept = covering(result.comparisons)
    if not kept or len(kept) == len(result.comparisons):
        doc["pooled"]["trials"] = list(result.comparisons) if kept else []
        return
    pooled = result.pooled_metrics(min_coverage=MIN_MOVEMENT_COVERAGE)
    doc["pooled"] = {"omega_B_rmse_deg_s": pooled.loc["omega_B", "rmse"], "omega_B_r": pooled.loc["omega_B", "r"],
                     "f_com_B_rmse_m_s2": pooled.loc["f_com_B", "rmse"], "f_com_B_r": pooled.loc["f_com_B", "r"],
                     "samples_compared": int(pooled.loc["omega_B", "n"] // 3), "trials": list(kept)}


def session_results(session, chains: dict, joint_trials: dict | None = None) -> dict:
    """The ``results.json`` content of a study of several sensors (:mod:`imubio.study.session`).

    Keys: ``format``, ``format_version``, ``study``, ``study_file``, ``sensors`` (each sensor's
    :func:`study_results`, by name, in the file's order), ``joints`` (each joint's
    :func:`imubio.chains.joint_imu.joint_figures`, by name) and ``warnings`` (each text prefixed
    with its sensor). ``chains``: each sensor's chain result; ``joint_trials``:
    :func:`imubio.chains.joint_imu.compare_session`'s.
    """

    sensors = {name: study_results(chains[name]) for name in session.sensors}
    specs = {j.name: j for j in session.joints}
    return {"format": FORMAT, "format_version": FORMAT_VERSION, "study": session.name,
            "study_file": Path(session.path).name, "sensors": sensors,
            "joints": {name: joint_figures(specs[name], trials) for name, trials in (joint_trials or {}).items()},
            "warnings": [f"{name}: {w}" for name, doc in sensors.items() for w in doc["warnings"]]}


def _tidy(value):
    """JSON-ready: numpy to Python, floats at :data:`DIGITS` significant digits, NaN → null."""
    if isinstance(value, dict):
        return {str(k): _tidy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_tidy(v) for v in np.asarray(value, dtype=object).tolist()] \
            if isinstance(value, np.ndarray) else [_tidy(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            return None
        v = float(f"{v:.{DIGITS}g}")
        return 0.0 if v == 0 else v  # no "-0.0"
    return value


def dumps(doc: dict) -> str:
    """``results.json`` text: fixed float precision and key order, so reruns are byte-identical.

    Examples
    --------
    >>> print(dumps({"a_s": np.float64(1 / 3), "b": [np.nan, -0.0]}), end="")
    {
      "a_s": 0.333333,
      "b": [
        null,
        0.0
      ]
    }
    """
    return json.dumps(_tidy(doc), indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def load(path: str | Path) -> dict:
    """Read a ``results.json``."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


def trials_table(result_or_doc) -> pd.DataFrame:
    """The tidy per-trial table: one row a trial, one column a figure (unit in the name).

    Takes a chain's result or a ``results.json`` dict, of either chain: the same columns
    come first (``study``, ``alignment``, ``trial`` and :data:`imubio.contract.TRIAL_KEYS`;
    a study of several sensors: one row a sensor and trial, ``sensor`` after ``study``),
    then the chain's own. Per-axis lists become ``_x``, ``_y``, ``_z`` columns; nested
    tables (the motion chain's ``stages``) and matrices stay in ``results.json``. The
    study's calibration (delays, cut-off, R_B_S error against the truth where there is
    one) repeats on each row, so tables of many studies stack.
    """
    doc = result_or_doc if isinstance(result_or_doc, dict) else study_results(result_or_doc)
    if "sensors" in doc:  # several sensors: each one's rows, its name after the study's
        tables = [trials_table(d).assign(sensor=name) for name, d in doc["sensors"].items()]
        table = pd.concat(tables, ignore_index=True)
        return table[["study", "sensor", *[c for c in table.columns if c not in ("study", "sensor")]]]
    doc = _tidy(doc)
    rows = []
    for name, trial in doc["trials"].items():
        row = {"study": doc["study"], "alignment": doc.get("alignment", "static_poses"), "trial": name}
        row.update({key: trial.get(key) for key in TRIAL_KEYS})
        for key, value in trial.items():
            if isinstance(value, dict) or key in row:
                continue
            if isinstance(value, list):
                if value and isinstance(value[0], list):  # a matrix (R_B_S): results.json only
                    continue
                stem, unit = key.split("_xyz_") if "_xyz_" in key else (key, "")
                row.update({f"{stem}_{a}_{unit}".rstrip("_"): v for a, v in zip("xyz", value, strict=True)})
            else:
                row[key] = value
        for key in STUDY_COLUMNS:
            if key in doc and key not in row:
                row[key] = doc[key]
        truth = doc.get("truth_errors")
        if truth:
            row["R_B_S_error_deg"] = truth["R_B_S_error_deg"]
            row["delay_gyro_error_ms"] = (doc["delay_gyro_s"] - truth["delay_gyro_true_s"]) * 1e3
        rows.append(row)
    return pd.DataFrame(rows)
