"""The paper's processing chain on a study, one step a function.

Each notebook calls one or two of these steps; each step calls the tested math in
``calibration``, ``markers``, ``kinematics`` and ``signals`` and adds no new maths of
its own. Data flow one way::

    study file → recordings (io) → sensor characterisation (01)
               → five-pose calibration R_B_S, cluster → thigh (02)
               → marker reference ω_B and COM specific force (03)
               → IMU ω_B and COM specific force by eq. 6, time alignment, metrics (04)

Nothing here writes files: results are returned to the notebook that asked.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from imubio import calibration, kinematics, markers, metrics, rotations, sensor, signals
from imubio.errors import DegenerateInputError, StudyError
from imubio.io import Trial, read_c3d, read_imu_csv
from imubio.study import Recording, Study

#: How far either side of a saturated gyro sample the low-pass filter smears the
#: clipping; samples within it are left out of the metrics too [s].
SATURATION_GUARD_S = 0.05
#: Samples at each end of a trial left out of the metrics (filter edge effects) [s].
EDGE_S = 0.5


# --------------------------------------------------------------------------- loading
@dataclass(frozen=True)
class ImuSignals:
    """The IMU's raw outputs for one recording, on the recording's own clock.

    Attributes
    ----------
    name : str
    time : ndarray, shape (N,) — sample times on the IMU clock [s]
    rate : float — sample rate [Hz]
    accel_raw, gyro_raw : ndarray, shape (N, 3) — sensor outputs, in the study's
        ``imu.units`` (volts, or already m/s² and rad/s), axes x, y, z of S
    """

    name: str
    time: np.ndarray
    rate: float
    accel_raw: np.ndarray
    gyro_raw: np.ndarray


def load_imu(study: Study, recording: Recording) -> ImuSignals:
    """Read the IMU channels of ``recording`` (C3D analog channels or a CSV file)."""
    labels = list(study.imu.accel_channels) + list(study.imu.gyro_channels)
    if study.imu.source == "c3d":
        trial = read_c3d(recording.c3d)
        values = trial.analogs_of(labels)
        time, rate = trial.analog_time, float(trial.analog_rate)
    else:
        time, values = read_imu_csv(recording.csv, study.imu.csv_time_column, labels)
        steps = np.diff(time)
        if time.size < 2 or not np.all(steps > 0):
            raise StudyError(f"{recording.csv}: the time column {study.imu.csv_time_column!r} "
                             "must increase strictly; sort the file or fix the clock")
        rate = float(1.0 / np.median(steps))
    return ImuSignals(recording.name, np.asarray(time, float), rate,
                      np.asarray(values[:, :3], float), np.asarray(values[:, 3:], float))


def load_markers(recording: Recording) -> Trial:
    """Read the C3D file (markers) of ``recording``."""
    if recording.c3d is None:
        raise StudyError(f"recording {recording.name!r} has no C3D file, but markers are needed")
    return read_c3d(recording.c3d)


def sensor_specs(study: Study) -> tuple[sensor.AnalogSensorSpec, sensor.AnalogSensorSpec]:
    """The accelerometer and gyroscope specs the study names (datasheet values).

    When the study's IMU is already in SI units (``imu.units = "SI"``), the specs are
    restated in those units (zero 0, sensitivity 1, rails converted), so the same
    characterisation and saturation checks apply.
    """
    specs = sensor.spec_by_name(study.imu.accel_model), sensor.spec_by_name(study.imu.gyro_model)
    if study.imu.units == "V":
        return specs
    return tuple(replace(s, nominal_zero=0.0, nominal_sensitivity=1.0,
                         rails=tuple((r - s.nominal_zero) / s.nominal_sensitivity for r in s.rails))
                 for s in specs)


# ----------------------------------------------------------- 01 characterisation
def characterise_sensor(study: Study, g: float = 9.81) -> calibration.SensorCalibration:
    """Offsets, sensitivities and gyro axes from the static characterisation set (01).

    Several characterisation files are joined end to end; each must hold its own
    rests and turns.
    """
    parts = [load_imu(study, rec) for rec in study.characterisation]
    rates = {p.rate for p in parts}
    if len(rates) != 1:
        raise StudyError(f"the characterisation files have different IMU rates {sorted(rates)} Hz; "
                         "record them at one rate")
    acc = np.concatenate([p.accel_raw for p in parts])
    gyr = np.concatenate([p.gyro_raw for p in parts])
    accel_spec, gyro_spec = sensor_specs(study)
    return calibration.characterise(acc, gyr, parts[0].rate, turn_angle_deg=study.turn_angle_deg,
                                    g=g, accel_spec=accel_spec, gyro_spec=gyro_spec)


# ------------------------------------------------------------ 02 five-pose calibration
@dataclass(frozen=True)
class SegmentCalibration:
    """What the static poses give (02): R_B_S by eq. 1–5 and the cluster-to-segment link.

    Attributes
    ----------
    fit : calibration.RotationFit
        ``fit.R`` is ``R_B_S``; residuals per pose, covariance, predicted error.
    poses : pandas.DataFrame
        One row per pose: the measured specific force in S and gravity direction in B.
    reference_M : ndarray, shape (M, 3) — the cluster's reference configuration [m]
    R_M_B : ndarray, shape (3, 3) — segment frame B in the cluster frame M
    p_M_com : ndarray, shape (3,) — segment COM (B's origin) in M [m]
    f_S : ndarray, shape (P, 3) — mean calibrated specific force per pose, in S [m/s²]
    up_B : ndarray, shape (P, 3) — the lab's up direction per pose, in B (unit)
    """

    fit: calibration.RotationFit
    poses: pd.DataFrame
    reference_M: np.ndarray
    R_M_B: np.ndarray
    p_M_com: np.ndarray
    f_S: np.ndarray
    up_B: np.ndarray

    @property
    def R_B_S(self) -> np.ndarray:
        """The sensor-to-segment rotation (maps S coordinates into B)."""
        return self.fit.R


def _still_frames(trial: Trial, imu: ImuSignals, rest: slice) -> np.ndarray:
    """Marker frame indices that fall inside an IMU rest (same clock, within a few ms)."""
    t0, t1 = imu.time[rest.start], imu.time[rest.stop - 1]
    return np.flatnonzero((trial.point_time >= t0) & (trial.point_time <= t1))


def pose_measurements(study: Study, sensor_cal: calibration.SensorCalibration,
                      g: float = 9.81) -> tuple[np.ndarray, np.ndarray, list, list]:
    """Per static pose: mean calibrated specific force in S, and lab-up in B from markers.

    Returns ``f_S (P, 3)``, ``up_B (P, 3)``, the per-pose cluster points and the per-pose
    (R_G_B, COM_G) so that the cluster-to-segment link can be formed.
    """
    seg = study.segment
    f_S, up_B, clusters, frames = [], [], [], []
    for rec in study.poses:
        imu = load_imu(study, rec)
        trial = load_markers(rec)
        rests = calibration.find_rests(imu.accel_raw, imu.gyro_raw, imu.rate) \
            if len(imu.time) > 2 * imu.rate else []
        if not rests:
            raise DegenerateInputError(
                f"pose {rec.name!r}: the IMU shows no still stretch of at least 1 s; each "
                "static pose must be held still for ≥ 2 s (the paper's second measurement set)")
        rest = max(rests, key=lambda r: r.stop - r.start)
        still = _still_frames(trial, imu, rest)
        if still.size == 0:
            raise DegenerateInputError(f"pose {rec.name!r}: no marker frames fall inside the "
                                       "IMU's still stretch; check that markers and IMU overlap in time")
        anat = trial.markers(list(seg.anatomical))[still]
        with np.errstate(all="ignore"):
            mean_anat = np.nanmean(anat, axis=0)
        if not np.all(np.isfinite(mean_anat)):
            missing = [lab for lab, ok in zip(seg.anatomical, np.isfinite(mean_anat).all(1)) if not ok]
            raise DegenerateInputError(f"pose {rec.name!r}: anatomical marker(s) {missing} are "
                                       "missing throughout the still stretch")
        R_G_B, com_G = markers.segment_frame(*mean_anat, side=seg.side,
                                             com_fraction=seg.com_fraction)
        f_acc, _ = sensor_cal.apply(imu.accel_raw[rest], imu.gyro_raw[rest])
        f_S.append(f_acc.mean(axis=0))
        up_B.append(R_G_B.T @ np.array([0.0, 0.0, 1.0]))
        clusters.append(trial.markers(list(seg.cluster))[still])
        frames.append((R_G_B, com_G))
    return np.array(f_S), np.array(up_B), clusters, frames


def calibrate_segment(study: Study, sensor_cal: calibration.SensorCalibration,
                      poses: tuple[int, ...] | None = None, g: float = 9.81) -> SegmentCalibration:
    """R_B_S from the static poses by eq. 1–5, and the cluster-to-segment link (02).

    Parameters
    ----------
    poses : tuple of int, optional
        Indices of the poses to use (default: all); used to show what a degenerate
        pose set does.
    """
    f_S, up_B, clusters, frames = pose_measurements(study, sensor_cal, g=g)
    use = list(range(len(f_S))) if poses is None else list(poses)
    fit = calibration.fit_rotation(f_S[use], up_B[use] * np.linalg.norm(f_S[use], axis=1)[:, None])
    reference_M = markers.cluster_reference(clusters[use[0]])
    R_M_B, p_M_com = [], []
    for i in use:
        cf = markers.fit_cluster(np.nanmean(clusters[i], axis=0)[None], reference_M)
        R_G_M, p_G_M = cf.R_G_M[0], cf.p_G_M[0]
        R_G_B, com_G = frames[i]
        R_M_B.append(R_G_M.T @ R_G_B)
        p_M_com.append(R_G_M.T @ (com_G - p_G_M))
    R_M_B = Rotation.from_matrix(np.array(R_M_B)).mean().as_matrix()
    names = [study.poses[i].name for i in use]
    table = pd.DataFrame({
        "pose": names,
        "|f_S| [m/s²]": np.linalg.norm(f_S[use], axis=1),
        "up_B x": up_B[use, 0], "up_B y": up_B[use, 1], "up_B z": up_B[use, 2],
        "residual [deg]": np.degrees(fit.residuals),
    }).set_index("pose")
    return SegmentCalibration(fit, table, reference_M, R_M_B, np.mean(p_M_com, axis=0),
                              f_S[use], up_B[use])
