"""Validation against the digital twin's ground truth (``data/truth/``).

Only the notebooks' cells marked as validation, and the tests, call this module:
it reads what a lab never has (the true sensor parameters, ``R_B_S``, the true ω).
Each function turns an estimate and the truth into an error with units, stated in
the same frame as the estimate:

* The library defines the sensor frame S by the accelerometer (x along its x axis,
  y in its x–y plane), while the twin states its truth in the housing frame. The
  truth is carried into the accelerometer-defined frame before comparing, so that
  the chip-mounting misalignment of the twin's accelerometer is not counted as an
  error of the estimate.

The goals are ``docs/goals.md``'s table; they are module constants so notebooks and
tests assert the same numbers.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from imubio import characterisation, rotations, signals
from imubio.chains import orientation
from imubio.chains.unit import characterise_noise
from imubio.comparison import MIN_MOVEMENT_COVERAGE, covering
from imubio.study.truth import TwinTruth
from imubio.units import STANDARD_GRAVITY

#: The accuracy each notebook must show on the twin (``docs/goals.md``, the "goal now" column).
GOALS = {
    "accel_offset_mg": 1.0,
    "accel_sensitivity_pct": 0.1,
    "gyro_bias_dps": 0.05,
    "gyro_sensitivity_pct": 0.3,
    "gyro_misalignment_deg": 0.2,
    "R_B_S_error_deg": 0.2,
    "marker_omega_rmse_dps": 0.75,
    "gyro_omega_rmse_dps": 0.75,
    "gyro_omega_r": 0.999,
    "com_force_rmse_mps2": 0.05,
    "com_force_r": 0.999,
    "delay_error_ms": 0.2,
    "outlook_inclination_rmse_deg": 0.5,
    "outlook_com_rise_error_m": 0.02,
    "noise_white_density_pct": 5.0,
    "noise_bias_instability_pct": 25.0,
    "noise_intervals_missing_truth": 0,
}
#: The knee's goals on every natural rise of a twin session, headings from the markers
#: (``docs/goals.md``, ``docs/joint_angles.md``): RMSE of each ISB angle against the truth [°].
#: A joint's goals, apart from :data:`GOALS` (the one-sensor study's, one figure of merit each).
KNEE_GOALS_DEG = {"flexion": 0.5, "adduction": 1.0, "internal_rotation": 1.0}


def accel_defined_frame(K: np.ndarray) -> np.ndarray:
    """``R_X_S``: the accelerometer-defined sensor frame S expressed in the frame X of ``K``.

    Parameters
    ----------
    K : ndarray, shape (3, 3)
        Accelerometer sensitivity matrix mapping specific force in X to volts [V/(m/s²)];
        row k is channel k's sensitive axis times its sensitivity.

    Returns
    -------
    ndarray, shape (3, 3)
        Columns: S's x (along row 0), y (row 1 made perpendicular), z = x × y, in X.

    Examples
    --------
    >>> accel_defined_frame(2.0 * np.eye(3)).round(3).tolist()
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    K = np.asarray(K, float)
    x = K[0] / np.linalg.norm(K[0])
    y = K[1] - (K[1] @ x) * x
    y /= np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)])


def _unit_rows(K: np.ndarray) -> np.ndarray:
    return K / np.linalg.norm(K, axis=1, keepdims=True)


def characterisation_errors(cal: characterisation.SensorCalibration, truth: dict) -> pd.DataFrame:
    """Per-axis errors of a sensor characterisation against the twin's true parameters.

    Returns a table indexed by axis with: accelerometer offset [mg] and sensitivity
    [%], gyro bias [°/s], sensitivity [%] and axis misalignment relative to the
    accelerometer axis [°] (the error of the small rotation a_k × g_k between each
    accelerometer axis and its gyro axis, both sides in the accelerometer frame).
    """
    acc_t, gyr_t = truth["accelerometer"], truth["gyroscope"]
    K_a = np.array(acc_t["matrix_V_per_m_s2"])
    K_g = np.array(gyr_t["matrix_V_per_rad_s"])
    s_a, s_g = np.linalg.norm(K_a, axis=1), np.linalg.norm(K_g, axis=1)
    R_H_S = accel_defined_frame(K_a)  # the twin states its unit in its housing frame H
    a_true = _unit_rows(K_a) @ R_H_S
    g_true = _unit_rows(K_g) @ R_H_S
    m_true = np.cross(a_true, g_true)
    m_est = np.cross(cal.accel.axes_S, cal.gyro.axes_S)
    return pd.DataFrame({
        "accel_offset_mg": np.abs(cal.accel.zero_V - acc_t["zero_V"]) / s_a / STANDARD_GRAVITY * 1e3,
        "accel_sensitivity_pct": np.abs(cal.accel.sensitivity / s_a - 1) * 100,
        "gyro_bias_dps": np.degrees(np.abs(cal.gyro.bias_V - gyr_t["zero_V"]) / s_g),
        "gyro_sensitivity_pct": np.abs(cal.gyro.sensitivity / s_g - 1) * 100,
        "gyro_misalignment_deg": np.degrees(np.linalg.norm(m_est - m_true, axis=1)),
    }, index=pd.Index(list("xyz"), name="axis"))


#: The goals that need a long still recording (``[noise]`` in the study): the other goals apply
#: to every twin study, these only to one that has it.
NOISE_GOALS = ("noise_white_density_pct", "noise_bias_instability_pct", "noise_intervals_missing_truth")


def noise_errors(channels, truth: dict) -> pd.DataFrame:
    """Per channel: the noise coefficients by Allan deviation against the twin's truth.

    ``channels`` are ``unit.characterise_noise``'s (accel x, y, z, gyro x, y, z); the
    truth is ``truth["noise"]`` (one-sided white density at the recorded samples, bias
    instability B, rate random walk K, all SI). Columns: the errors [%] of the one-sided
    white density and of B, whether each one's confidence interval holds the truth, and
    K's error [%] where the +½ slope showed (NaN elsewhere; not a goal).
    """
    if "noise" not in truth:
        raise KeyError("the twin's truth has no 'noise' section: it was generated without a still recording")
    t = truth["noise"]
    rows = []
    for k, c in enumerate(channels):
        p, r2 = c.params, np.sqrt(2.0)
        w, B, K = t["white_density_one_sided"][k], t["bias_instability"][k], t["rate_random_walk"][k]
        rows.append({"channel": c.channel,
                     "white density error [%]": abs(p.density_one_sided / w - 1) * 100,
                     "white interval holds truth": bool(p.white_ci[0] * r2 <= w <= p.white_ci[1] * r2),
                     "bias instability error [%]": abs(p.bias_instability / B - 1) * 100,
                     "BI interval holds truth": bool(p.bias_instability_ci[0] <= B <= p.bias_instability_ci[1]),
                     "rate random walk error [%]": abs(p.rate_random_walk / K - 1) * 100})
    return pd.DataFrame(rows).set_index("channel")


def noise_goal_figures(errors: pd.DataFrame) -> dict[str, float]:
    """The noise goals' figures of merit from :func:`noise_errors` (worst channel; misses counted)."""
    return {"noise_white_density_pct": float(errors["white density error [%]"].max()),
            "noise_bias_instability_pct": float(errors["bias instability error [%]"].max()),
            "noise_intervals_missing_truth": int((~errors["white interval holds truth"]).sum()
                                                 + (~errors["BI interval holds truth"]).sum())}


def rotation_error_deg(R_B_S_est: np.ndarray, truth: dict) -> float:
    """Angle of ``R_est⁻¹ R_true`` [°], with the truth in the accelerometer-defined frame."""
    R_H_S = accel_defined_frame(np.array(truth["accelerometer"]["matrix_V_per_m_s2"]))
    R_B_S_true = np.array(truth["R_B_S"]) @ R_H_S  # truth.json's R_B_S is to the twin's housing H
    return float(np.degrees(rotations.rotation_angle(R_B_S_est.T @ R_B_S_true)))


def truth_series(path) -> pd.DataFrame:
    """The twin's true ω_B [rad/s] and COM specific force [m/s²] of one trial (CSV)."""
    return pd.read_csv(path)


def true_omega_at(series: pd.DataFrame, time: np.ndarray) -> np.ndarray:
    """True ω_B at the given optical-clock times, shape (N, 3) [rad/s]."""
    cols = ["omega_B_x", "omega_B_y", "omega_B_z"]
    return signals.resample(series["time_s"].to_numpy(), series[cols].to_numpy(), time)


def require(goals: pd.DataFrame, enforce: bool = True) -> None:
    """Fail a validation cell when a goal is missed: raise with the table, or, with
    ``enforce=False`` (a cohort run, which records the goals in ``results.json`` instead of
    stopping a subject), print one line naming the missed goals.

    Examples
    --------
    >>> require(check_goals({"delay_error_ms": 0.1}))
    >>> require(check_goals({"delay_error_ms": 0.3}), enforce=False)
    goals missed (not asserted in this run): delay_error_ms
    """
    applies = goals["applies"].astype(bool) if "applies" in goals else True
    missed = list(goals.index[~goals["pass"].astype(bool) & applies])
    if not missed:
        return
    if enforce:
        raise AssertionError(f"goals missed: {', '.join(missed)}\n{goals}")
    print(f"goals missed (not asserted in this run): {', '.join(missed)}")


def characterisation_goals(sensor_cal, truth: dict, noise_channels=None) -> tuple[pd.DataFrame | None, pd.DataFrame]:
    """Notebook 01's goals against the twin's truth: the default calibration's worst errors and,
    with a still recording's ``noise_channels`` (``unit.characterise_noise``), the noise goals.

    Returns ``(noise errors per channel or None, the goals table of :func:`check_goals`)``.
    """
    worst = characterisation_errors(sensor_cal, truth).max()
    measured = {k: float(worst[k]) for k in worst.index}
    noise = None
    if noise_channels is not None:  # the Allan deviation against the twin's true noise
        noise = noise_errors(noise_channels, truth)
        measured.update(noise_goal_figures(noise))
    return noise, check_goals(measured)


#: Goals that are the paper's thigh's only: a gyro's r ≥ 0.999 needs the thigh's fast rotation
#: (peaks of 100-odd °/s in a sit-to-stand); the shank turns about four times more slowly,
#: so the same gyro error is a larger share of its signal. Other segments are held to the
#: RMSE goal, and their r is shown (docs/sessions.md).
THIGH_ONLY_GOALS = ("gyro_omega_r",)


def check_goals(measured: dict[str, float], segment_kind: str = "thigh") -> pd.DataFrame:
    """Table of measured figures against the goals, with a pass column.

    ``r`` goals are minima, every other goal a maximum. For a segment other than the thigh,
    the goals of :data:`THIGH_ONLY_GOALS` are shown but do not apply: the table then has
    an ``applies`` column, and :func:`require` skips those rows.

    Examples
    --------
    >>> check_goals({"gyro_omega_r": 0.9995, "delay_error_ms": 0.3})["pass"].tolist()  # 0.2 ms goal
    [True, False]
    >>> check_goals({"gyro_omega_r": 0.995}, segment_kind="shank")[["pass", "applies"]].values.tolist()
    [[False, False]]
    """
    rows = []
    for key, value in measured.items():
        goal = GOALS[key]
        ok = value >= goal if key.endswith("_r") else value <= goal
        rows.append({"figure of merit": key, "measured": value, "goal": goal,
                     "kind": "min" if key.endswith("_r") else "max", "pass": bool(ok)})
        if segment_kind != "thigh":
            rows[-1]["applies"] = key not in THIGH_ONLY_GOALS
    return pd.DataFrame(rows).set_index("figure of merit")


#: The twin's natural-speed sit-to-stand: rise time 1.5–2.2 s, around the mean self-selected rise of
#: 1.91 s in 50 adults (Kerr et al. 1997, Clin Biomech 12(4):236–245); the fast trial: ≈ 0.9 s.
NATURAL_RISE_S = (1.5, 2.2)


def is_natural_trial(truth: dict, name: str) -> bool:
    """Whether the twin's trial ``name`` is a natural-speed one (by its true rise time)."""
    rise = truth["trials"][name]["rise_time_s"]
    return NATURAL_RISE_S[0] <= rise <= NATURAL_RISE_S[1]


def marker_omega_errors(truth: TwinTruth, marker_trials: dict) -> pd.DataFrame:
    """RMSE of the markers' ω_B against the twin's true ω_B, per trial [°/s].

    ``truth`` is the study's (``study.truth()``); ``marker_trials`` maps trial names to
    ``contract.SegmentTrial`` (with its COM). Columns: per axis
    and over all three axes together; ``natural`` marks the natural-speed trials (the
    goal's population).
    """
    rows = []
    for name, mk in marker_trials.items():
        true = true_omega_at(truth_series(truth.series_path(name)), mk.time)
        ok = np.isfinite(true).all(1) & np.isfinite(mk.omega_B).all(1)
        err = np.degrees(mk.omega_B[ok] - true[ok])
        rms = np.sqrt((err ** 2).mean(axis=0))
        rows.append({"trial": name, "x [°/s]": rms[0], "y [°/s]": rms[1], "z [°/s]": rms[2],
                     "all axes [°/s]": float(np.sqrt((err ** 2).mean())),
                     "natural": is_natural_trial(truth, name)})
    return pd.DataFrame(rows).set_index("trial")


def saturation_check(truth: TwinTruth, comparisons: dict) -> pd.DataFrame:
    """Per trial: truly saturated gyro samples, how many were missed, how many entered the metrics
    (``truth``: the study's, ``study.truth()``)."""
    rows = []
    for name, c in comparisons.items():
        series = truth_series(truth.series_path(name))
        true_sat = series["gyro_saturated"].to_numpy() > 0
        rows.append({"trial": name, "truly saturated": int(true_sat.sum()),
                     "flagged": int(c.saturated.sum()), "missed": int((true_sat & ~c.saturated).sum()),
                     "in the metrics": int((true_sat & c.used).sum())})
    return pd.DataFrame(rows).set_index("trial")


def goal_figures(result) -> dict[str, float]:
    """Every goal's figure of merit from a ``pipeline.StudyResult`` on a twin study.

    The same figures notebooks 01–04 assert, computed in one place (for the tests and
    ``results.json``). Keys as :data:`GOALS`.
    """
    study, truth = result.study, result.study.truth()
    worst = characterisation_errors(result.sensor_cal, truth).max()
    figures = {k: float(worst[k]) for k in worst.index}
    figures["R_B_S_error_deg"] = rotation_error_deg(result.segment_cal.R_B_S, truth)
    errors = marker_omega_errors(truth, result.segments)
    figures["marker_omega_rmse_dps"] = float(errors.loc[errors["natural"], "all axes [°/s]"].max())
    pooled = covered_pooled_metrics(result)
    figures["gyro_omega_rmse_dps"] = float(pooled.loc["omega_B", "rmse"])
    figures["gyro_omega_r"] = float(pooled.loc["omega_B", "r"])
    figures["com_force_rmse_mps2"] = float(pooled.loc["f_com_B", "rmse"])
    figures["com_force_r"] = float(pooled.loc["f_com_B", "r"])
    figures["delay_error_ms"] = abs(result.delay_gyro_s - truth["delay_gyro_s"]) * 1e3
    table = orientation.outlook_table(orientation.outlook(result))
    natural = table.loc[[is_natural_trial(truth, name) for name in table.index]]
    figures["outlook_inclination_rmse_deg"] = float(natural["inclination_rmse_deg"].max())
    figures["outlook_com_rise_error_m"] = float(natural["com_rise_error_m"].abs().max())
    if study.noise and "noise" in truth:  # notebook 01's Allan deviation, when the study has a still recording
        figures.update(noise_goal_figures(noise_errors(characterise_noise(study, result.sensor_cal), truth)))
    return figures


def truth_figures(result) -> dict:
    """What ``results.json`` keeps of a static-pose chain's ``result`` on a twin study: every
    goal's figure (:func:`goal_figures`), the true delay and the truly saturated gyro samples (in
    all, missed by the flagging, left in the metrics) under ``truth_errors``, and the ``goals``."""
    with warnings.catch_warnings():  # the outlook's warnings are notebook 07's to show
        warnings.simplefilter("ignore")
        errors = goal_figures(result)
    truth = result.study.truth()
    errors["delay_gyro_true_s"] = truth["delay_gyro_s"]
    saturation = saturation_check(truth, result.comparisons).sum()
    errors["saturated_true_samples"] = int(saturation["truly saturated"])
    errors["saturated_missed_samples"] = int(saturation["missed"])
    errors["saturated_in_metrics_samples"] = int(saturation["in the metrics"])
    return {"truth_errors": errors, "goals": dict(GOALS)}


def covered_pooled_metrics(result) -> pd.DataFrame:
    """The pooled metrics the goals are stated for: over the trials whose metrics cover at least
    :data:`imubio.comparison.MIN_MOVEMENT_COVERAGE` of their movement (a trial whose gyro clipped
    over most of its movement has metrics of its still parts only), as ``results.json`` pools them;
    over every trial when none covers that much."""
    if not covering(result.comparisons, MIN_MOVEMENT_COVERAGE):
        return result.pooled_metrics()
    return result.pooled_metrics(min_coverage=MIN_MOVEMENT_COVERAGE)


#: The goals each sensor of a study of several meets on its own (docs/goals.md, docs/sessions.md).
SENSOR_GOALS = ("R_B_S_error_deg", "gyro_omega_rmse_dps", "gyro_omega_r", "com_force_rmse_mps2", "com_force_r")


def sensor_goals(chains: dict) -> pd.DataFrame:
    """Each sensor's single-sensor goals (:data:`SENSOR_GOALS`) on a twin session: one row a
    sensor and figure (``chains``: each sensor's static-pose chain result, by name)."""
    tables = {}
    for name, result in chains.items():
        truth = result.study.truth()
        pooled = covered_pooled_metrics(result)
        tables[name] = check_goals(segment_kind=result.study.segment.kind, measured={
            "R_B_S_error_deg": rotation_error_deg(result.segment_cal.R_B_S, truth),
            "gyro_omega_rmse_dps": float(pooled.loc["omega_B", "rmse"]),
            "gyro_omega_r": float(pooled.loc["omega_B", "r"]),
            "com_force_rmse_mps2": float(pooled.loc["f_com_B", "rmse"]),
            "com_force_r": float(pooled.loc["f_com_B", "r"])})
        if "applies" not in tables[name]:
            tables[name]["applies"] = True
    return pd.concat(tables, names=["sensor"])
