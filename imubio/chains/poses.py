"""What the five static poses give (02), and how well each subset of them fixes R_B_S.

:class:`SegmentCalibration` (R_B_S by eq. 1–5, the lab's vertical, the cluster-to-segment link)
and :func:`pose_subsets`, which take values, not the study; the steps that read the study's poses
(``pose_measurements``, ``calibrate_segment``) are :mod:`imubio.chains.pipeline`'s. All importable
from it, as notebook 02 calls them.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import pandas as pd

from imubio import alignment
from imubio.errors import DegenerateInputError
from imubio.files.c3d import Trial
from imubio.study.recordings import ImuSignals

#: Largest residual angle a static pose may leave in eq. 1–5 before it is reported [deg]:
#: far above sensor and marker noise, so a larger one means a wrong up axis, labels or pose.
POSE_RESIDUAL_WARN_DEG = 3.0
#: Largest rotation rate a static pose's stillest second may show and still be used [°/s rms]:
#: postural sway while holding a pose is about 1 °/s; more is a movement, not a pose.
POSE_SWAY_MAX_DPS = 3.0
#: Fewest static poses with which ``lab_vertical="auto"`` estimates the true vertical.
AUTO_VERTICAL_MIN_POSES = 4


# ------------------------------------------------------------ 02 five-pose calibration
@dataclass(frozen=True)
class SegmentCalibration:
    """What the static poses give (02): R_B_S by eq. 1–5 and the cluster-to-segment link.

    Attributes
    ----------
    fit : alignment.RotationFit
        ``fit.R_B_S``; residuals per pose, covariance, predicted error.
    poses : pandas.DataFrame
        One row per pose: the measured specific force in S and gravity direction in B.
    reference_M : ndarray, shape (M, 3) — the cluster's reference configuration [m]
    R_M_B : ndarray, shape (3, 3) — segment frame B in the cluster frame M
    p_M_com : ndarray, shape (3,) — segment COM (B's origin) in M [m]
    f_S : ndarray, shape (P, 3) — mean calibrated specific force per pose, in S [m/s²]
    up_B : ndarray, shape (P, 3) — the true up direction per pose, in B (unit)
    up_G : ndarray, shape (3,) — the true up direction in the lab frame G (unit)
    lab_vertical : str — how up_G was found: ``"estimate"`` (fitted with R_B_S) or ``"given"``
    R_G_B : ndarray, shape (P, 3, 3) — thigh orientation per pose, from the markers
    map_covariance_S : ndarray, shape (9, 9) or None — the characterisation's error common to
        every ``f_S`` (``AccelCalibration.map_covariance``), carried into every fit's covariance
    """

    fit: alignment.RotationFit
    poses: pd.DataFrame
    reference_M: np.ndarray
    R_M_B: np.ndarray
    p_M_com: np.ndarray
    f_S: np.ndarray
    up_B: np.ndarray
    up_G: np.ndarray
    lab_vertical: str
    R_G_B: np.ndarray
    map_covariance_S: np.ndarray | None = None

    @property
    def R_B_S(self) -> np.ndarray:
        """The sensor-to-segment rotation (maps S coordinates into B)."""
        return self.fit.R_B_S


def _still_frames(trial: Trial, imu: ImuSignals, rest: slice) -> np.ndarray:
    """Marker frame indices that fall inside an IMU rest (same clock, within a few ms)."""
    t0, t1 = imu.time[rest.start], imu.time[rest.stop - 1]
    return np.flatnonzero((trial.point_time >= t0) & (trial.point_time <= t1))


def _exact_axis(segment) -> dict:
    """The frame builder's ``exact_axis`` keyword when the study chose one (else the builder's
    own default, the same convention)."""
    return {} if segment.exact_axis is None else {"exact_axis": segment.exact_axis}


def pose_subsets(segment_cal: SegmentCalibration, error_of=None) -> pd.DataFrame:
    """How well every subset of the static poses fixes R_B_S (02): eq. 1–5 on each.

    One row per subset of two or more poses, worst-conditioned first: the condition
    number of its geometry (1–2 for well-spread gravity directions, large when they
    bunch), the predicted 1σ error of R [°], and whether the fit warned. A subset whose
    directions are parallel cannot be fitted and says so (``condition`` infinite).

    Parameters
    ----------
    segment_cal : SegmentCalibration
    error_of : callable, optional
        ``error_of(R_B_S) -> float`` [°], e.g. the error against a twin's truth; adds an
        ``actual [°]`` column.
    """
    names = list(segment_cal.poses.index)
    rows = []
    for size in range(2, len(names) + 1):
        for subset in combinations(range(len(names)), size):
            idx = list(subset)
            row = {"poses": "+".join(names[i] for i in idx), "n": size}
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    sub = alignment.fit_rotation(segment_cal.f_S[idx], segment_cal.up_B[idx],
                                                 map_covariance_S=segment_cal.map_covariance_S)
                except DegenerateInputError:
                    sub = None
            if sub is None:
                row.update({"condition": np.inf, "predicted [°]": np.nan, "warned": True})
                if error_of is not None:
                    row["actual [°]"] = np.nan
            else:
                row.update({"condition": sub.condition, "predicted [°]": sub.predicted_error_deg,
                            "warned": bool(caught)})
                if error_of is not None:
                    row["actual [°]"] = float(error_of(sub.R_B_S))
            rows.append(row)
    return pd.DataFrame(rows).set_index("poses").sort_values("condition", ascending=False, kind="stable")
