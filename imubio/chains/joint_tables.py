"""A joint's compared trials as tables, figures and files (step 3's results of :mod:`imubio.chains.joint_imu`).

:class:`JointTrial` (one trial's joint angles from the IMUs and the markers, and their metrics), a
table of every trial (:func:`joint_table`), Bland–Altman of the peak flexion
(:func:`peak_flexion_agreement`), the trials no gyro clipped (:func:`unclipped`), what
``results.json`` keeps (:func:`joint_figures`) and the angles sample by sample
(:func:`angles_table`, :func:`write_angles`). Importable from :mod:`imubio.chains.joint_imu` too.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from imubio import joints, metrics


@dataclass(frozen=True)
class JointTrial:
    """One trial's joint angles from the IMUs and from the markers.

    Attributes
    ----------
    name : str
    joint, side : str
    heading : str — how the headings were made to agree (:data:`HEADINGS`)
    time : ndarray, shape (N,) — the proximal study's marker samples, optical clock [s]
    angles_imu, angles_markers : ndarray, shape (N, 3) — flexion, ab/adduction, internal
        rotation [°] (:data:`imubio.joints.ANGLE_NAMES`)
    used : ndarray of bool, shape (N,) — the samples compared (both finite, edges off)
    still : slice — the still start the headings were matched over
    heading_turn_deg : float — the turn applied to the distal IMU segment [°]
    saturated : ndarray of bool, shape (N,) — samples near which either IMU sat at a rail
        (where the chain keeps its flags, as the paper's chain does; else all False)
    """

    name: str
    joint: str
    side: str
    heading: str
    time: np.ndarray
    angles_imu: np.ndarray
    angles_markers: np.ndarray
    used: np.ndarray
    still: slice
    heading_turn_deg: float
    saturated: np.ndarray

    @property
    def angle_names(self) -> tuple[str, str, str]:
        return joints.ANGLE_NAMES[self.joint]

    def metrics(self) -> dict[str, float]:
        """RMSE [°] and r per angle, and the peak flexion of both systems [°]."""
        a, b = self.angles_imu[self.used], self.angles_markers[self.used]
        rmse = metrics.rmse(a, b)
        r = metrics.pearson_r(a, b)
        out = {}
        for k, nm in enumerate(self.angle_names):
            out[f"{nm}_rmse_deg"] = float(rmse[k])
            out[f"{nm}_r"] = float(r[k])
        out["peak_flexion_imu_deg"] = float(a[:, 0].max())
        out["peak_flexion_markers_deg"] = float(b[:, 0].max())
        out["heading_turn_deg"] = self.heading_turn_deg
        return out


def joint_table(trials: dict[str, JointTrial]) -> pd.DataFrame:
    """One row per trial: :meth:`JointTrial.metrics` (RMSE and r per angle, peak flexion)."""
    return pd.DataFrame({n: t.metrics() for n, t in trials.items()}).T.rename_axis("trial")


def peak_flexion_agreement(trials: dict[str, JointTrial]) -> dict[str, float]:
    """Bland–Altman of the peak flexion across trials, IMU − markers [°]: bias and the 95 %
    limits of agreement (:func:`imubio.metrics.bland_altman`; at least two trials)."""
    table = joint_table(trials)
    bias, lo, hi = metrics.bland_altman(table["peak_flexion_imu_deg"].to_numpy(float),
                                        table["peak_flexion_markers_deg"].to_numpy(float))
    return {"bias_deg": float(bias), "lower_deg": float(lo), "upper_deg": float(hi),
            "n_trials": len(table)}


def angles_table(trial: JointTrial) -> pd.DataFrame:
    """One trial's joint angles frame by frame, as ``imubio run`` writes them
    (``joints/<joint>_<trial>.csv``): the time on the optical clock [s], each angle from the IMUs
    and from the markers [°], whether the sample is compared and whether a gyro sat at a rail.

    Examples
    --------
    >>> t = JointTrial("rise", "knee", "right", "markers", np.array([0.0, 0.01]),
    ...                np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]), np.full((2, 3), np.nan),
    ...                np.array([True, False]), slice(0, 1), 0.0, np.zeros(2, bool))
    >>> list(angles_table(t).columns)[:3]
    ['time_s', 'flexion_imu_deg', 'adduction_imu_deg']
    """
    columns = {"time_s": np.round(trial.time, 6)}
    for source, values in (("imu", trial.angles_imu), ("markers", trial.angles_markers)):
        for k, angle in enumerate(joints.ANGLE_NAMES[trial.joint]):
            columns[f"{angle}_{source}_deg"] = np.round(values[:, k], 3)
    columns["compared"] = trial.used.astype(int)
    columns["gyro_saturated"] = trial.saturated.astype(int)
    return pd.DataFrame(columns)


def write_angles(trials: dict[str, dict[str, JointTrial]], folder: Path) -> list[Path]:
    """Every joint's and trial's :func:`angles_table` as ``folder/<joint>_<trial>.csv`` (the joint's
    name with spaces as ``_``): 1e-3° and 1 µs, far below the angles' noise (0.1° and more)."""
    written = []
    for joint, by_trial in trials.items():
        folder.mkdir(parents=True, exist_ok=True)
        for name, trial in by_trial.items():
            path = folder / f"{re.sub(r'[^A-Za-z0-9_-]+', '_', joint)}_{name}.csv"
            angles_table(trial).to_csv(path, index=False, lineterminator="\n", na_rep="")
            written.append(path)
    return written


def unclipped(trials: dict[str, JointTrial]) -> dict[str, JointTrial]:
    """The trials where neither gyro sat at a rail over the samples compared (their peaks are measured)."""
    return {n: t for n, t in trials.items() if not (t.saturated & t.used).any()}


def joint_figures(spec, trials: dict[str, JointTrial]) -> dict:
    """What ``results.json`` keeps of one joint (``spec``: a :class:`imubio.study.session.JointSpec`):
    its sensors and heading, per trial :meth:`JointTrial.metrics` with the samples compared and
    clipped, and the Bland–Altman of the peak flexion over the unclipped trials (None below two)."""
    first = next(iter(trials.values()), None)
    clean = unclipped(trials)
    return {
        "joint": spec.joint, "proximal_sensor": spec.proximal, "distal_sensor": spec.distal,
        "side": None if first is None else first.side, "heading": None if first is None else first.heading,
        "angles": list(joints.ANGLE_NAMES[spec.joint]),
        "trials": {n: {**t.metrics(), "samples_compared": int(t.used.sum()),
                       "saturated_samples": int((t.saturated & t.used).sum())} for n, t in trials.items()},
        "peak_flexion_trials": list(clean),
        "peak_flexion_agreement": peak_flexion_agreement(clean) if len(clean) >= 2 else None,
    }
