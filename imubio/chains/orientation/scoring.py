"""Scoring an orientation estimate as the BROAD benchmark does, and BROAD's own trials.

BROAD (D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD — A benchmark for robust
inertial orientation estimation", Data 6(7):72, 2021) scores an estimate ``q_est`` of the
orientation of S in the earth frame E against the optical ``q_ref`` by the error rotation
``q_est ⊗ q_ref⁻¹``, split into heading (about the vertical) and inclination. A BROAD
trial is read through the suite's one HDF5 and pose-table readers (:mod:`imubio.files.imu_files`,
:mod:`imubio.files.pose_files`), the ones the study path uses too.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio import rotations, suite
from imubio.chains.orientation.filters import orientation_madgwick, orientation_vqf
from imubio.errors import DegenerateInputError, LabelError, StudyError, TableError
from imubio.files.imu_files import read_imu_hdf5
from imubio.files.pose_files import read_pose_hdf5, read_pose_table
from imubio.files.tables import TableLayout

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "error_angles", "heading_offset", "remove_heading_offset", "orientation_rmse",
    "BroadTrial", "load_broad", "BROAD_FOLDER", "BROAD_TRIALS", "BROAD_PUBLISHED", "BROAD_MADGWICK_GAIN",
    "broad_estimates", "broad_scores", "broad_published",
]


def _error_quaternion(q_est: ArrayLike, q_ref: ArrayLike) -> np.ndarray:
    """q_est ⊗ q_ref⁻¹: the estimate's error expressed in the earth frame, w ≥ 0."""
    q_est = np.asarray(q_est, float)
    q_ref = np.asarray(q_ref, float)
    if q_est.shape != q_ref.shape or q_est.ndim != 2 or q_est.shape[1] != 4:
        raise DegenerateInputError(f"q_est has shape {q_est.shape} and q_ref {q_ref.shape}; "
                                   "expected both (N, 4), the same samples")
    q_est = q_est / np.linalg.norm(q_est, axis=1, keepdims=True)
    q_ref = q_ref / np.linalg.norm(q_ref, axis=1, keepdims=True)
    d = rotations.quat_multiply(q_est, rotations.quat_conjugate(q_ref))
    return d * np.where(d[:, :1] < 0, -1.0, 1.0)


def error_angles(q_est: ArrayLike, q_ref: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Total, heading and inclination error of each sample, as the BROAD benchmark defines them.

    The error rotation ``q_e = q_est ⊗ q_ref⁻¹`` (in the earth frame) is split into a
    rotation about the vertical (heading) after a rotation about a horizontal axis
    (inclination): ``q_e = q_z(h) ⊗ q_xy(i)``. Then ``total = 2 arccos|w|``,
    ``heading = 2 arctan|z / w|`` and ``inclination = 2 arccos √(w² + z²)``.

    Parameters
    ----------
    q_est, q_ref : array_like, shape (N, 4)
        Estimated and reference orientation of the same body in the same earth frame
        (z up), scalar first. NaN rows (reference lost) give NaN errors.

    Returns
    -------
    dict of ndarray, shape (N,)
        ``total``, ``heading``, ``inclination`` [rad], all ≥ 0; ``heading_signed`` [rad] in (−π, π].

    Examples
    --------
    >>> tilt = [np.cos(0.05), np.sin(0.05), 0.0, 0.0]        # 0.1 rad about x
    >>> turn = [np.cos(0.15), 0.0, 0.0, np.sin(0.15)]        # 0.3 rad about z
    >>> e = error_angles([rotations.quat_multiply(turn, tilt)], [[1.0, 0, 0, 0]])
    >>> [round(float(e[k][0]), 6) for k in ("heading", "inclination")]
    [0.3, 0.1]
    """
    d = _error_quaternion(q_est, q_ref)
    w, x, y, z = d.T
    # The same angles as the arccos forms above, written with arctan2, which keeps full
    # precision near zero error (arccos of 1 − ε loses half the digits).
    with np.errstate(invalid="ignore"):
        return {
            "total": 2.0 * np.arctan2(np.sqrt(x ** 2 + y ** 2 + z ** 2), w),
            "heading": 2.0 * np.abs(np.arctan2(z, w)),
            "heading_signed": 2.0 * np.arctan2(z, w),
            "inclination": 2.0 * np.arctan2(np.sqrt(x ** 2 + y ** 2), np.sqrt(w ** 2 + z ** 2)),
        }


def heading_offset(q_est: ArrayLike, q_ref: ArrayLike, mask: ArrayLike | None = None) -> float:
    """The constant heading offset between a 6-D estimate and the reference [rad].

    The circular mean of the signed heading error over ``mask`` (default: every sample
    with a reference). A 6-D filter cannot know the heading; removing this one constant
    leaves its drift.
    """
    h = error_angles(q_est, q_ref)["heading_signed"]
    use = np.isfinite(h) if mask is None else np.asarray(mask, bool) & np.isfinite(h)
    if not use.any():
        raise DegenerateInputError("no sample has both an estimate and a reference; no heading offset")
    return float(np.angle(np.mean(np.exp(1j * h[use]))))


def remove_heading_offset(q_E_S: ArrayLike, offset_rad: float) -> NDArray[np.float64]:
    """``q_z(−offset) ⊗ q_E_S``: the estimate turned about the vertical by −offset."""
    half = -0.5 * float(offset_rad)
    return rotations.quat_multiply([np.cos(half), 0.0, 0.0, np.sin(half)], np.asarray(q_E_S, float))


def orientation_rmse(q_est: ArrayLike, q_ref: ArrayLike, mask: ArrayLike | None = None,
                     *, remove_heading: bool = False) -> dict[str, float]:
    """Total, heading and inclination RMSE [°] over ``mask``, in the BROAD benchmark's manner.

    Parameters
    ----------
    q_est, q_ref : array_like, shape (N, 4)
        Estimate and reference, same earth frame (see :func:`error_angles`).
    mask : array_like of bool, shape (N,), optional
        Samples scored (BROAD: its ``movement`` samples); NaN references sit out.
    remove_heading : bool
        Remove the constant heading offset first (:func:`heading_offset`): for 6-D
        estimates, whose heading has no reference. The inclination error is unaffected.

    Returns
    -------
    dict
        ``total_rmse_deg``, ``heading_rmse_deg``, ``inclination_rmse_deg``, ``n``.
    """
    q_est = np.asarray(q_est, float)
    use = np.ones(len(q_est), bool) if mask is None else np.asarray(mask, bool)
    if use.shape != (len(q_est),):
        raise DegenerateInputError(f"mask has shape {use.shape}; expected ({len(q_est)},)")
    if remove_heading:
        q_est = remove_heading_offset(q_est, heading_offset(q_est, q_ref, use))
    e = error_angles(q_est, q_ref)
    ok = use & np.isfinite(e["total"])
    if not ok.any():
        raise DegenerateInputError("no scored sample has a reference orientation")
    out = {f"{k}_rmse_deg": float(np.degrees(np.sqrt(np.mean(e[k][ok] ** 2))))
           for k in ("total", "heading", "inclination")}
    out["n"] = int(ok.sum())
    return out


@dataclass(frozen=True)
class BroadTrial:
    """One BROAD trial: IMU and the optical orientation of the IMU's rigid body.

    Attributes
    ----------
    name : str
    rate : float — sampling rate [Hz] (both systems, resampled by the authors)
    gyr_S : ndarray, shape (N, 3) [rad/s]; acc_S : (N, 3) [m/s²]; mag_S : (N, 3) [µT]
    movement : ndarray of bool, shape (N,) — the samples the benchmark scores
    q_ref : ndarray, shape (N, 4) — optical orientation of the body in ENU, NaN where lost
    p_ref : ndarray, shape (N, 3) — optical position [m]
    """

    name: str
    rate: float
    gyr_S: np.ndarray
    acc_S: np.ndarray
    mag_S: np.ndarray
    movement: np.ndarray
    q_ref: np.ndarray
    p_ref: np.ndarray

    @property
    def time(self) -> np.ndarray:
        """Sample times from the first sample [s]."""
        return np.arange(len(self.gyr_S)) / self.rate


def load_broad(path: str | Path) -> BroadTrial:
    """Read a BROAD trial: the suite's ``<trial>_imu.h5`` with its ``<trial>_pose.csv``
    beside it (``data/real/broad``), or one of the benchmark's own ``.hdf5`` files.

    Read through :func:`imubio.files.imu_files.read_imu_hdf5` and, for the optical poses,
    :func:`~imubio.files.pose_files.read_pose_hdf5` (``opt_quat``, ``opt_pos`` in the same file) or
    :func:`~imubio.files.pose_files.read_pose_table` (``time_s, qw, qx, qy, qz, x_m, y_m, z_m``):
    the readers the study path uses, so both see the same checks.

    Raises
    ------
    StudyError
        A missing file, dataset or column (named), or arrays of different lengths.
    """

    path = Path(path)
    if not path.is_file():
        raise StudyError(f"{path}: no such BROAD file; expected <trial>_imu.h5 (with <trial>_pose.csv) "
                         "or a BROAD .hdf5 file")
    name = path.stem.removesuffix("_imu")
    pose = path.with_name(f"{name}_pose.csv")
    try:
        time, data = read_imu_hdf5(path, ("imu_gyr", "imu_acc", "imu_mag", "movement"))
        try:  # the benchmark's own file holds the optical poses too
            _, q_ref, p_ref = read_pose_hdf5(path, "opt_quat", "opt_pos")
        except LabelError:  # the suite's excerpt: beside it, in a pose table
            if not pose.is_file():
                raise StudyError(f"{path}: the optical orientation is in {pose.name}, which is missing") from None
            _, q_ref, p_ref = read_pose_table(pose, TableLayout(header_rows=1, time_column="time_s"),
                                              ["qw", "qx", "qy", "qz"], ["x_m", "y_m", "z_m"])
    except (LabelError, TableError) as err:
        raise StudyError(f"BROAD trial {name}: {err}; a BROAD file has imu_gyr, imu_acc, imu_mag, "
                         "movement and the attribute sampling_rate, the optical poses in opt_quat, "
                         f"opt_pos or in {pose.name}") from None
    n = len(time)
    if n < 2:
        raise StudyError(f"{path}: {n} sample(s); a BROAD trial has thousands")
    if len(q_ref) != n:
        raise StudyError(f"{path}: the IMU has {n} samples and the optical reference {len(q_ref)}; "
                         "BROAD's files hold both on the same samples")
    return BroadTrial(name, float(1.0 / time[1]), data["imu_gyr"].astype(float), data["imu_acc"].astype(float),
                      data["imu_mag"].astype(float), data["movement"].astype(bool), q_ref, p_ref)


#: The suite's BROAD excerpts (data/real/broad, 30 s windows of the benchmark's trials).
BROAD_FOLDER = suite.current().data / "real" / "broad"
BROAD_TRIALS = ("07_undisturbed_fast_rotation_B", "24_disturbed_tapping_A")

#: What the benchmark's repository reports for its two example filters (9-D), per trial,
#: at the parameters best over all 39 trials (its "TAGP"), over each full trial's movement
#: samples [°]: dlaidig/broad, example_code/out/results_madgwick_average_rmse.json and
#: results_mahony_average_rmse.json (Madgwick β = 0.12; Mahony Kp = 0.74, Ki = 0.0012).
BROAD_PUBLISHED = {
    ("07_undisturbed_fast_rotation_B", "Madgwick 9-D (β = 0.12)"): (4.9963, 4.3266, 2.4993),
    ("07_undisturbed_fast_rotation_B", "Mahony 9-D (Kp = 0.74, Ki = 0.0012)"): (5.2328, 4.8985, 1.8409),
    ("24_disturbed_tapping_A", "Madgwick 9-D (β = 0.12)"): (1.7684, 1.2425, 1.2584),
    ("24_disturbed_tapping_A", "Mahony 9-D (Kp = 0.74, Ki = 0.0012)"): (2.1462, 1.8923, 1.0126),
}
#: BROAD's best Madgwick gain over all its trials (its TAGP), used to run Madgwick like it.
BROAD_MADGWICK_GAIN = 0.12


def broad_estimates(trial: BroadTrial) -> dict[str, np.ndarray]:
    """The filters' orientations of one BROAD trial, keyed by a label: VQF 9-D and 6-D,
    Madgwick 9-D (β as BROAD's best) and 6-D (ahrs's default β), each ``q_E_S`` (N, 4)."""
    g, a, m, fs = trial.gyr_S, trial.acc_S, trial.mag_S, trial.rate
    return {"VQF 9-D": orientation_vqf(g, a, fs, m), "VQF 6-D": orientation_vqf(g, a, fs),
            f"Madgwick 9-D (β = {BROAD_MADGWICK_GAIN})": orientation_madgwick(g, a, fs, m, gain=BROAD_MADGWICK_GAIN),
            "Madgwick 6-D": orientation_madgwick(g, a, fs)}


def broad_scores(trial: BroadTrial, estimates: dict[str, np.ndarray]) -> pd.DataFrame:
    """BROAD's total, heading and inclination RMSE [°] over the movement samples, per filter.

    6-D estimates (label containing ``6-D``) are scored after removing their constant
    heading offset (:func:`heading_offset`), since they have no heading reference.
    """
    import pandas as pd  # pandas only for the tables

    rows = {label: orientation_rmse(q, trial.q_ref, trial.movement, remove_heading="6-D" in label)
            for label, q in estimates.items()}
    return pd.DataFrame(rows).T.rename_axis("filter")


def broad_published(name: str) -> pd.DataFrame:
    """:data:`BROAD_PUBLISHED` for one trial, as a table like :func:`broad_scores`'."""
    import pandas as pd  # pandas only for the tables

    rows = {f: dict(zip(("total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg"), v, strict=True))
            for (t, f), v in BROAD_PUBLISHED.items() if t == name}
    return pd.DataFrame(rows).T.rename_axis("filter")
