"""How far each sensor's IMU segment is from its markers' in an exported trial, and the warning
when it is far enough that OpenSense's IK would follow an error."""

from __future__ import annotations

import warnings

import numpy as np

from imubio import rotations
from imubio.errors import DegenerateGeometryWarning
from imubio.exports.opensense_session.orientations import SessionTrial

__all__ = ["AGREEMENT_WARN_DEG", "agreement", "warn_disagreement"]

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


def warn_disagreement(name: str, checks: dict) -> None:
    """Warn for each column of trial ``name`` whose worst angle in ``checks`` (:func:`agreement`) is over
    :data:`AGREEMENT_WARN_DEG`."""
    for column, entry in checks.items():
        worst = max(v for k, v in entry.items() if np.isfinite(v))
        if worst > AGREEMENT_WARN_DEG:
            warnings.warn(f"trial {name!r}, {column}: the IMU's segment orientation is {worst:.1f}° from the "
                          f"markers' ({', '.join(f'{k} {v:g}' for k, v in entry.items())}; more than "
                          f"{AGREEMENT_WARN_DEG:g}°): OpenSense's IK would follow it. Check that sensor's R_B_S "
                          "(its poses or motion), its channels' axes, the segment's landmarks, and whether its "
                          "gyro clipped in this trial (a drift over the trial, not at its still start), before IK",
                          DegenerateGeometryWarning, stacklevel=3)
