"""The IMU against the markers for one trial, on common samples, and the metrics (04).

``compare_trial`` puts a trial's marker kinematics (a :class:`imubio.contract.SegmentTrial`) on the
IMU's samples (an :class:`imubio.contract.ImuTrial` rotated into B), each sensor with its own delay, and carries
the IMU's specific force to the COM by eq. 6; ``TrialComparison.metrics`` and
:func:`pooled_metrics` are the RMSE and Pearson r the goals are stated for. ω in °/s,
specific force in m/s².
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from imubio import kinematics, metrics, signals
from imubio.contract import Comparison, peak_norm
from imubio.errors import DegenerateInputError

#: Samples at each end of a trial left out of the metrics (filter edge effects) [s].
EDGE_S = 0.5
#: The one metrics stage of the static-pose chain: the IMU as compared with the markers.
STAGE = "compared"
#: A sample is part of a trial's movement when the markers' |ω_B| exceeds this [°/s] (the
#: markers', since a clipped gyro reads its rail); the still start of imubio.chains.joint_imu's too.
MOVING_DPS = 10.0
#: A trial whose metrics cover less of its movement than this fraction is warned about and,
#: where asked (:func:`pooled_metrics`), left out of the pooled numbers.
MIN_MOVEMENT_COVERAGE = 0.5


@dataclass(frozen=True)
class TrialComparison(Comparison):
    """IMU against markers for one trial, time-aligned on the IMU's samples (04): the static
    chain's :class:`imubio.contract.Comparison`, one stage (:data:`STAGE`).

    Attributes
    ----------
    name : str
    time : ndarray, shape (N,) — IMU sample times moved onto the optical clock [s]
    omega_imu_B, omega_markers_B : ndarray, shape (N, 3) [rad/s]
    f_imu_B, f_markers_B : ndarray, shape (N, 3) — COM specific force [m/s²]
    used : ndarray of bool, shape (N,) — samples that enter the metrics
    saturated : ndarray of bool, shape (N,)
    excluded : ndarray of bool, shape (N,) — saturated samples and their guard band
    """

    name: str
    time: np.ndarray
    omega_imu_B: np.ndarray
    omega_markers_B: np.ndarray
    f_imu_B: np.ndarray
    f_markers_B: np.ndarray
    used: np.ndarray
    saturated: np.ndarray
    excluded: np.ndarray

    def pairs(self):
        """``(quantity, imu, markers, unit)`` for ω [°/s] and COM specific force [m/s²],
        over the samples that enter the metrics."""
        deg = np.degrees(1.0)
        yield "omega_B", self.omega_imu_B[self.used] * deg, self.omega_markers_B[self.used] * deg, "deg/s"
        yield "f_com_B", self.f_imu_B[self.used], self.f_markers_B[self.used], "m/s^2"

    @property
    def moving(self) -> np.ndarray:
        """bool (N,): the samples where the markers' |ω_B| exceeds :data:`MOVING_DPS`."""
        with np.errstate(invalid="ignore"):
            return np.degrees(np.linalg.norm(self.omega_markers_B, axis=1)) > MOVING_DPS

    @property
    def movement_coverage(self) -> float:
        """The fraction of the movement's samples (:attr:`moving`) that enter the metrics;
        NaN when the trial never moves. Clipping with its guard band, or marker gaps, over
        the movement leave metrics of the still parts only: this says how much they cover."""
        moving = self.moving
        return float((moving & self.used).sum() / moving.sum()) if moving.any() else float("nan")

    def coverage_warning(self, min_coverage: float = MIN_MOVEMENT_COVERAGE) -> str | None:
        """The text ``results.json`` warns with when the metrics cover less than ``min_coverage``
        of the movement (None otherwise): how much, what removed the rest, what to do."""
        coverage = self.movement_coverage
        if not coverage < min_coverage:
            return None
        moving = self.moving
        kept, clipped = int((moving & self.used).sum()), int((moving & self.excluded).sum())
        other = int(moving.sum()) - kept - clipped
        return (f"trial {self.name!r}: its metrics cover {coverage:.0%} of the movement ({kept} of "
                f"{int(moving.sum())} samples above {MOVING_DPS:g} °/s; {clipped} saturated or in a guard band, "
                f"{other} at an edge or in a marker gap): they describe the still "
                "parts, not the movement, and the trial is left out of the pooled numbers. Record it with a gyro of "
                "a wider range (and give imu.gyro_rails), or leave it out of sit_to_stand.files")

    def metrics(self) -> pd.DataFrame:
        """RMSE and Pearson r per axis: ω in °/s, specific force in m/s²."""
        rows = []
        for quantity, a, b, unit in self.pairs():
            for k, axis in enumerate("xyz"):
                rows.append({"trial": self.name, "stage": STAGE, "quantity": quantity, "axis": axis,
                             "unit": unit,
                             "rmse": float(metrics.rmse(a[:, k], b[:, k])),
                             "r": float(metrics.pearson_r(a[:, k], b[:, k])),
                             "n": int(np.isfinite(a[:, k] - b[:, k]).sum())})
        return pd.DataFrame(rows)

    def metric_rows(self) -> pd.DataFrame:
        """:meth:`metrics` (the one stage's rows, columns of :data:`imubio.contract.METRIC_COLUMNS`)."""
        return self.metrics()

    def compared_series(self) -> tuple[dict[str, tuple[np.ndarray, str]], np.ndarray]:
        """ω_B and the COM's specific force from the IMU and the markers on the IMU's samples,
        with their units, and :attr:`used`."""
        return ({"omega_B_imu": (self.omega_imu_B, "rad/s"), "omega_B_markers": (self.omega_markers_B, "rad/s"),
                 "f_com_B_imu": (self.f_imu_B, "m/s^2"), "f_com_B_markers": (self.f_markers_B, "m/s^2")}, self.used)

    def figures(self) -> dict:
        """The trial's figures in ``results.json``: the four pooled metrics, saturated and
        excluded samples, per-axis RMSE, peak |ω_B| by each system and the duration."""
        pooled = pooled_metrics({self.name: self})
        out = {"omega_B_rmse_deg_s": pooled.loc["omega_B", "rmse"], "omega_B_r": pooled.loc["omega_B", "r"],
               "f_com_B_rmse_m_s2": pooled.loc["f_com_B", "rmse"], "f_com_B_r": pooled.loc["f_com_B", "r"],
               "samples_compared": int(pooled.loc["omega_B", "n"] // 3),
               "saturated_samples": int(self.saturated.sum()), "excluded_samples": int(self.excluded.sum())}
        # each axis's RMSE as metrics() computes it, without its table and correlations
        per_axis = {q: [float(metrics.rmse(a[:, k], b[:, k])) for k in range(3)] for q, a, b, _ in self.pairs()}
        out["omega_B_rmse_xyz_deg_s"] = per_axis["omega_B"]
        out["f_com_B_rmse_xyz_m_s2"] = per_axis["f_com_B"]
        # Peak |ω_B| over the compared samples, by each system: the figure a clinic reads.
        out["omega_B_peak_imu_deg_s"] = peak_norm(self.omega_imu_B[self.used]) * np.degrees(1.0)
        out["omega_B_peak_markers_deg_s"] = peak_norm(self.omega_markers_B[self.used]) * np.degrees(1.0)
        out["duration_s"] = float(self.time[-1] - self.time[0])
        return out


def angular_acceleration_B(imu) -> np.ndarray:
    """ω̇_B of an IMU trial rotated into B (``imu.omega_B``, filtered), shape (N, 3) [rad/s²]."""
    return signals.derivative(imu.omega_B, imu.fs)


def force_at(imu, lever_arm_B: np.ndarray) -> np.ndarray:
    """Specific force at the point ``lever_arm_B`` from the sensor [m, in B] by eq. 6, from an
    IMU trial rotated into B (``imu.f_sensor_B``, ``imu.omega_B``); shape (N, 3) [m/s²], in B."""
    return kinematics.point_acceleration(imu.f_sensor_B, imu.omega_B, angular_acceleration_B(imu),
                                         np.asarray(lever_arm_B, float))


def compare_trial(mk, ik, delay_gyro_s: float,
                  delay_accel_s: float, lever_arm_B: np.ndarray) -> TrialComparison:
    """Put the marker kinematics on the IMU's samples, each sensor with its own delay.

    ``mk`` is the trial's :class:`imubio.contract.SegmentTrial` (with its COM), ``ik`` its
    :class:`imubio.contract.ImuTrial` rotated into B. The IMU's specific force is carried from
    the sensor to the COM along ``lever_arm_B`` (sensor → COM, in B [m]) by eq. 6.
    """
    omega_m = signals.resample(mk.time, mk.omega_B, ik.time - delay_gyro_s)
    f_m = signals.resample(mk.time, mk.f_com_B, ik.time - delay_accel_s)
    edge = int(round(EDGE_S * ik.fs))
    inner = np.zeros(len(ik.time), bool)
    inner[edge:len(ik.time) - edge] = True
    used = (inner & ~ik.excluded & np.isfinite(omega_m).all(1) & np.isfinite(f_m).all(1)
            & np.isfinite(ik.omega_B).all(1))
    if used.sum() < ik.fs:
        raise DegenerateInputError(
            f"trial {ik.name!r}: only {int(used.sum())} of {len(used)} IMU samples can be compared "
            f"(after {EDGE_S} s edges, saturated stretches and marker gaps); a comparison needs at "
            "least 1 s. Check the trial, or leave it out of sit_to_stand.files")
    return TrialComparison(ik.name, ik.time - delay_gyro_s, ik.omega_B, omega_m, force_at(ik, lever_arm_B),
                           f_m, used, ik.saturated, ik.excluded)


def covering(comparisons: dict[str, TrialComparison], min_coverage: float = MIN_MOVEMENT_COVERAGE
             ) -> dict[str, TrialComparison]:
    """The trials whose metrics cover at least ``min_coverage`` of their movement
    (:attr:`TrialComparison.movement_coverage`; a trial that never moves has nothing to miss)."""
    return {n: c for n, c in comparisons.items() if not c.movement_coverage < min_coverage}


def pooled_metrics(comparisons: dict[str, TrialComparison], *, min_coverage: float | None = None
                   ) -> pd.DataFrame:
    """RMSE and Pearson r over every trial and all three axes together.

    ω in °/s, specific force in m/s². This is the figure the goals are stated for. With
    ``min_coverage`` (e.g. :data:`MIN_MOVEMENT_COVERAGE`), the trials whose metrics cover less
    of their movement are left out (:func:`covering`); by default every trial is pooled.
    """
    if min_coverage is not None:
        kept = covering(comparisons, min_coverage)
        if not kept:
            raise DegenerateInputError(
                f"no trial's metrics cover {min_coverage:.0%} of its movement (the gyro clipped, or the markers "
                "have gaps, over every movement); nothing to pool. Pool without min_coverage to see the still parts")
        comparisons = kept
    rows = {}
    for per_trial in zip(*(c.pairs() for c in comparisons.values()), strict=True):
        quantity, unit = per_trial[0][0], per_trial[0][3]
        a = np.concatenate([imu.ravel() for _, imu, _, _ in per_trial])
        b = np.concatenate([mark.ravel() for _, _, mark, _ in per_trial])
        rows[quantity] = {"unit": unit, "rmse": float(metrics.rmse(a, b)),
                          "r": float(metrics.pearson_r(a, b)), "n": int(np.isfinite(a - b).sum())}
    return pd.DataFrame(rows).T.astype({"rmse": float, "r": float, "n": int})
