"""Strapdown integration and the paper's outlook: a segment's inclination and COM from the IMU alone.

The paper stops at angular velocity and specific force and proposes "advanced
algorithms" for what comes next. Here the orientation comes from a filter
(:mod:`imubio.chains.orientation.filters`), the segment's sagittal inclination from the up
direction alone, and a position from the specific force integrated between two still
stretches (strapdown), against the markers of the study.

Frames. S the sensor, B the body segment, E the filter's earth frame (z up, see
:mod:`~imubio.chains.orientation.filters`), G the optical lab frame, L the level frame: G turned
so that the true vertical ``up_G`` is its z axis (:func:`level_frame`). Arrays are
time-first; SI units (rad/s, m/s², m, s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import cumulative_trapezoid

from imubio import rotations, signals
from imubio.chains.clocks import trial_imu
from imubio.chains.orientation.filters import orientation_madgwick, orientation_vqf
from imubio.chains.orientation.scoring import error_angles
from imubio.comparison import EDGE_S
from imubio.errors import DegenerateInputError, StudyError
from imubio.rests import find_rests
from imubio.units import LOCAL_GRAVITY

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "up_in_segment", "sagittal_inclination_deg", "Strapdown", "strapdown_position", "level_frame",
    "OutlookTrial", "outlook_trial", "outlook", "outlook_table",
]


# ------------------------------------------------------------------- segment inclination
def up_in_segment(R_X_B: ArrayLike, up_X: ArrayLike | None = None) -> NDArray[np.float64]:
    """The up direction expressed in the segment frame, ``R_X_Bᵀ up_X``, shape (N, 3).

    X is either frame the segment's orientation is known in: a filter's earth frame E
    (``R_E_B``; ``up_X`` defaults to its z axis) or the optical lab frame G (``R_G_B``; pass
    the true vertical found in the static poses, ``SegmentCalibration.up_G``).
    """
    R = np.asarray(R_X_B, float)
    up = np.array([0.0, 0.0, 1.0]) if up_X is None else np.asarray(up_X, float)
    return np.einsum("...ji,j->...i", R, up / np.linalg.norm(up))


def sagittal_inclination_deg(up_B: ArrayLike) -> NDArray[np.float64]:
    """Inclination of a segment from the vertical in its own sagittal plane [°].

    For an ISB segment frame (x anterior, y along the segment towards its proximal end,
    z to the right), the angle of the long axis y_B from the vertical about z_B:
    ``atan2(up_B · x_B, up_B · y_B)``. A thigh standing upright reads ≈ 0°, sitting
    (thigh horizontal, pointing forward) ≈ 90°. It uses only the up direction, which a
    6-D filter knows, so it does not depend on heading.

    Examples
    --------
    >>> sagittal_inclination_deg([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.5, 0.7]]).round(1).tolist()
    [0.0, 90.0, 45.0]
    """
    up = np.asarray(up_B, float)
    return np.degrees(np.arctan2(up[..., 0], up[..., 1]))


# ------------------------------------------------------------------------------ strapdown
@dataclass(frozen=True)
class Strapdown:
    """Velocity and position of the sensor between two still stretches (see :func:`strapdown_position`).

    Attributes
    ----------
    window : slice — the samples integrated (the last still sample before the motion to the
        first still sample after it)
    v_E : ndarray, shape (n, 3) — velocity in E after drift removal [m/s], zero at both ends
    p_E : ndarray, shape (n, 3) — position in E relative to the window's first sample [m]
    gravity_E : ndarray, shape (n, 3) — the gravity vector taken out of the specific force [m/s²]
    velocity_drift_E : ndarray, shape (3,) — the velocity at the window's end before the
        drift removal [m/s]: what the sensor errors integrated to
    """

    window: slice
    v_E: np.ndarray
    p_E: np.ndarray
    gravity_E: np.ndarray
    velocity_drift_E: np.ndarray


def _check_still(name: str, s, n: int) -> slice:
    if not isinstance(s, slice) or s.start is None or s.stop is None or not 0 <= s.start < s.stop <= n:
        raise DegenerateInputError(f"{name} is {s!r}; expected a slice of samples within 0..{n}, "
                                   "e.g. one of imubio.rests.find_rests' rests")
    return s


def strapdown_position(f_S: ArrayLike, q_E_S: ArrayLike, fs: float, still_start: slice,
                       still_end: slice, *, gravity: str = "rests", g: float = LOCAL_GRAVITY) -> Strapdown:
    """Position by strapdown integration between a still start and a still end.

    ``v̇_E = R_E_S f_S + g_E`` is integrated (trapezoid) from the last sample of
    ``still_start`` to the first of ``still_end``, starting from rest; since the sensor
    is still at the end too, the velocity it reaches there is drift, removed linearly in
    time, ``v(t) ← v(t) − (t − t₀)/(t₁ − t₀) · v(t₁)``; the position is the integral of
    that velocity. A constant error in the acceleration is removed exactly by this.

    Parameters
    ----------
    f_S : array_like, shape (N, 3)
        Calibrated specific force in S [m/s²].
    q_E_S : array_like, shape (N, 4)
        Orientation of S in E (z up), from :func:`orientation_vqf`.
    fs : float
        Sampling rate [Hz].
    still_start, still_end : slice
        The still stretches before and after the motion (samples).
    gravity : {"rests", "constant"}
        ``"constant"``: ``g_E = (0, 0, −g)``. ``"rests"`` (default): the gravity each still
        stretch senses (the mean of ``R_E_S f_S`` over it), carried from the first to the
        second as the sensed vertical turns from its direction in S at the start to that at
        the end. An accelerometer calibration leaves an error of a few mg that depends on
        the sensor's attitude; sitting and standing sense it differently, a step that the
        linear drift removal cannot take out but this does.
    g : float
        Gravity [m/s²] for ``gravity="constant"``.

    Returns
    -------
    Strapdown

    Examples
    --------
    >>> fs, n = 100.0, 400
    >>> t = np.arange(n) / fs
    >>> tau = np.clip((t - 1.0) / 2.0, 0, 1)                  # a 0.3 m minimum-jerk rise
    >>> acc_z = 0.3 * (60 * tau - 180 * tau ** 2 + 120 * tau ** 3) / 4.0 * ((t > 1) & (t < 3))
    >>> f_S = np.column_stack([np.zeros(n), np.zeros(n), 9.81 + acc_z + 0.02])  # a 2 mg bias
    >>> q = np.tile([1.0, 0, 0, 0], (n, 1))
    >>> sd = strapdown_position(f_S, q, fs, slice(0, 90), slice(310, n))
    >>> round(float(sd.p_E[-1, 2]), 4)
    0.3
    """
    f = np.asarray(f_S, float)
    q = np.asarray(q_E_S, float)
    if f.ndim != 2 or f.shape[1] != 3 or q.shape != (len(f), 4):
        raise DegenerateInputError(f"f_S has shape {f.shape} and q_E_S {q.shape}; expected (N, 3) and (N, 4)")
    if not (np.isfinite(fs) and fs > 0):
        raise DegenerateInputError(f"fs is {fs}; expected the sampling rate in Hz (> 0)")
    s0, s1 = _check_still("still_start", still_start, len(f)), _check_still("still_end", still_end, len(f))
    if s0.stop > s1.start:
        raise DegenerateInputError(f"still_start {s0} does not end before still_end {s1} begins; "
                                   "give the rest before the motion and the rest after it")
    win = slice(s0.stop - 1, s1.start + 1)
    R_E_S = rotations.matrix_from_quat(q)
    f_E = np.einsum("nij,nj->ni", R_E_S, f)
    if not np.isfinite(f_E[win]).all():
        raise DegenerateInputError("f_S or q_E_S has non-finite samples between the still stretches")
    if gravity == "constant":
        g_E = np.broadcast_to(np.array([0.0, 0.0, -g]), f_E[win].shape).copy()
    elif gravity == "rests":
        g0, g1 = -f_E[s0].mean(axis=0), -f_E[s1].mean(axis=0)
        up_S = R_E_S[:, 2, :]  # row z of R_E_S: E's up, expressed in S
        u0, u1 = (up_S[s].mean(axis=0) for s in (s0, s1))
        u0, u1 = u0 / np.linalg.norm(u0), u1 / np.linalg.norm(u1)
        a0 = np.arccos(np.clip(up_S[win] @ u0, -1.0, 1.0))
        a1 = np.arccos(np.clip(up_S[win] @ u1, -1.0, 1.0))
        frac = np.where(a0 + a1 > 0, a0 / np.maximum(a0 + a1, 1e-12), 0.0)[:, None]
        g_E = g0 + (g1 - g0) * frac
    else:
        raise DegenerateInputError(f"gravity is {gravity!r}; use 'rests' or 'constant'")
    a_E = f_E[win] + g_E
    t = np.arange(a_E.shape[0]) / fs
    v = cumulative_trapezoid(a_E, dx=1.0 / fs, axis=0, initial=0.0)
    drift = v[-1].copy()
    v = v - (t / t[-1])[:, None] * drift
    p = cumulative_trapezoid(v, dx=1.0 / fs, axis=0, initial=0.0)
    return Strapdown(win, v, p, g_E, drift)


# ---------------------------------------------------------------------- one twin trial
@dataclass(frozen=True)
class OutlookTrial:
    """A sit-to-stand trial from the IMU alone against the markers.

    Attributes
    ----------
    name : str
    time : ndarray, shape (N,) — IMU samples on the optical clock (gyro delay removed) [s]
    q_E_S : ndarray, shape (N, 4) — the filter's orientation of the sensor
    inclination_imu_deg, inclination_markers_deg : ndarray, shape (N,) — thigh sagittal
        inclination (:func:`sagittal_inclination_deg`); the markers' on the IMU's samples
    used : ndarray of bool, shape (N,) — samples in the inclination RMSE (0.5 s edges off)
    saturated : ndarray of bool, shape (N,) — a sensor channel at its rail
    strapdown : Strapdown — the sensor's integration over the rise
    com_imu_L, com_markers_L : ndarray, shape (n, 3) — COM displacement over the window in
        a level frame (z up) [m]; the IMU's turned about the vertical onto the markers' heading
    heading_deg : float — that turn (the 6-D filter's unknown heading) [°]
    heading_drift_deg : ndarray, shape (N,) — heading of the IMU's thigh orientation against
        the markers', less its mean over the first rest [°]: what a 6-D filter cannot hold
    """

    name: str
    time: np.ndarray
    q_E_S: np.ndarray
    inclination_imu_deg: np.ndarray
    inclination_markers_deg: np.ndarray
    used: np.ndarray
    saturated: np.ndarray
    strapdown: Strapdown
    com_imu_L: np.ndarray
    com_markers_L: np.ndarray
    heading_deg: float
    heading_drift_deg: np.ndarray

    @property
    def com_time(self) -> np.ndarray:
        """Times of the COM samples (the strapdown window), optical clock [s]."""
        return self.time[self.strapdown.window]

    def metrics(self) -> dict[str, float]:
        """Inclination RMSE [°], COM rise of both systems and its error [m], horizontal error [m]."""
        e = self.inclination_imu_deg[self.used] - self.inclination_markers_deg[self.used]
        rise_imu, rise_mk = float(self.com_imu_L[-1, 2]), float(self.com_markers_L[-1, 2])
        return {"inclination_rmse_deg": float(np.sqrt(np.mean(e ** 2))),
                "inclination_max_error_deg": float(np.abs(e).max()),
                "com_rise_imu_m": rise_imu, "com_rise_markers_m": rise_mk,
                "com_rise_error_m": rise_imu - rise_mk,
                "com_vertical_rmse_m": float(np.sqrt(np.nanmean((self.com_imu_L[:, 2]
                                                                 - self.com_markers_L[:, 2]) ** 2))),
                "com_horizontal_error_m": float(np.linalg.norm(self.com_imu_L[-1, :2] - self.com_markers_L[-1, :2])),
                "heading_drift_deg": float(np.nanmean(self.heading_drift_deg[self.strapdown.window.stop - 1:]))}


def level_frame(up_G: np.ndarray) -> np.ndarray:
    """``R_L_G``: the level frame L, the smallest rotation taking the true vertical onto z.

    Parameters
    ----------
    up_G : ndarray, shape (3,)
        The true vertical in the lab frame G (``SegmentCalibration.up_G``); any length.

    Returns
    -------
    R_L_G : ndarray, shape (3, 3)
        ``v_L = R_L_G @ v_G``; L's z axis is up, its heading G's.

    Examples
    --------
    >>> (level_frame(np.array([0.0, 0.0, 2.0])) == np.eye(3)).all()
    np.True_
    """
    up = up_G / np.linalg.norm(up_G)
    axis = np.cross(up, [0.0, 0.0, 1.0])
    s, c = np.linalg.norm(axis), float(up[2])
    if s < 1e-12:
        return np.eye(3)
    K = rotations.skew(axis / s)
    return np.eye(3) + s * K + (1 - c) * K @ K


def outlook_trial(result, name: str, *, method: str = "vqf", gravity: str = "rests") -> OutlookTrial:
    """Thigh inclination and COM rise of one sit-to-stand trial from the IMU alone.

    The calibrated IMU (``sensor_cal.apply`` on the raw outputs, nothing bridged or
    filtered: a clipped gyro stays clipped) goes through the orientation filter
    (``method``: ``"vqf"`` or ``"madgwick"``, 6-D); the thigh's orientation is
    ``R_E_B = R_E_S R_B_Sᵀ`` with R_B_S from the five poses. The COM is the sensor's
    strapdown position (:func:`strapdown_position` between the trial's first and last
    rest) plus the lever arm, ``p_com = p_S + R_E_B r_B``. The markers' inclination and COM
    are put on the IMU's samples with the gyro's and the accelerometer's delay.

    Parameters
    ----------
    result : pipeline.StudyResult
        The paper's chain on the study (``pipeline.run``): calibrations, marker and IMU
        kinematics, delays, lever arm.
    name : str
        A sit-to-stand trial of the study.
    method, gravity : str
        The orientation filter, and the gravity model of :func:`strapdown_position`.
    """
    return _outlook_trials(result, name, method, (gravity,))[gravity]


def _outlook_trials(result, name: str, method: str, gravities: tuple[str, ...]) -> dict[str, OutlookTrial]:
    """:func:`outlook_trial` under each gravity model in ``gravities``: the file, the filter, the
    inclinations and the heading once; the strapdown and the COM once a model."""

    recs = {r.name: r for r in result.study.sit_to_stand}
    if name not in recs:
        raise StudyError(f"no sit-to-stand trial {name!r} in the study; it has {sorted(recs)}")
    seg, mk = result.segment_cal, result.segments[name]
    raw = trial_imu(result.study, recs[name], result.sensor_cal)
    f_S, omega_S = result.sensor_cal.apply(raw.accel_raw, raw.gyro_raw)
    if method == "vqf":
        q = orientation_vqf(omega_S, f_S, raw.fs)
    elif method == "madgwick":
        q = orientation_madgwick(omega_S, f_S, raw.fs)
    else:
        raise DegenerateInputError(f"method is {method!r}; use 'vqf' or 'madgwick'")
    R_E_B = rotations.matrix_from_quat(q) @ seg.R_B_S.T
    incl_imu = sagittal_inclination_deg(up_in_segment(R_E_B))
    incl_mk = sagittal_inclination_deg(up_in_segment(mk.R_G_B, seg.up_G))
    incl_mk = signals.resample(mk.time, incl_mk[:, None], raw.time - result.delay_gyro_s)[:, 0]
    edge = int(round(EDGE_S * raw.fs))
    used = np.isfinite(incl_mk)
    used[:edge] = used[len(used) - edge:] = False
    rests = find_rests(raw.accel_raw, raw.gyro_raw, raw.fs)
    if len(rests) < 2:
        raise DegenerateInputError(f"trial {name!r}: the IMU shows {len(rests)} still stretch(es); "
                                   "strapdown needs one before the rise and one after (≥ 1 s each)")
    # Heading of the thigh, IMU against markers (both level frames), from the first rest on.
    q_L_B = rotations.quat_unwrap(rotations.quat_from_matrix(level_frame(seg.up_G) @ mk.R_G_B))
    q_L_B = signals.resample(mk.time, q_L_B, raw.time - result.delay_gyro_s)
    heading = np.unwrap(np.nan_to_num(error_angles(rotations.quat_from_matrix(R_E_B), q_L_B)["heading_signed"]))
    heading = np.where(np.isfinite(q_L_B).all(axis=1), heading, np.nan)
    drift = np.degrees(heading - np.nanmean(heading[rests[0]]))
    r_B = np.asarray(result.lever_arm_B, float)
    out = {}
    for gravity in gravities:  # only the strapdown and the COM depend on the gravity model
        sd = strapdown_position(f_S, q, raw.fs, rests[0], rests[-1], gravity=gravity)
        win = sd.window
        com_E = sd.p_E + R_E_B[win] @ r_B - R_E_B[win.start] @ r_B
        com_G = signals.resample(mk.time, mk.com_G, raw.time[win] - result.delay_accel_s)
        com_L = (com_G - com_G[0]) @ level_frame(seg.up_G).T
        # The 6-D heading is unknown: turn the IMU's horizontal path onto the markers' (2-D Procrustes).
        ok = np.isfinite(com_L).all(axis=1)
        a, b = com_E[ok, :2], com_L[ok, :2]
        psi = float(np.arctan2((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(), (a * b).sum()))
        c, s = np.cos(psi), np.sin(psi)
        com_imu_L = com_E @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
        out[gravity] = OutlookTrial(name, raw.time - result.delay_gyro_s, q, incl_imu, incl_mk, used,
                                    np.asarray(result.imu[name].saturated, bool), sd, com_imu_L, com_L,
                                    float(np.degrees(psi)), drift)
    return out


def outlook(result, *, method: str = "vqf", gravity: str = "rests") -> dict[str, OutlookTrial]:
    """:func:`outlook_trial` for every sit-to-stand trial of the study, keyed by trial name.

    Examples
    --------
    >>> from imubio import pipeline
    >>> from imubio.study import load_study
    >>> trials = outlook(pipeline.run(load_study()))
    >>> m = trials["sts_natural_1"].metrics()
    >>> bool(m["inclination_rmse_deg"] < 0.5 and abs(m["com_rise_error_m"]) < 0.02)
    True
    """
    return {rec.name: outlook_trial(result, rec.name, method=method, gravity=gravity)
            for rec in result.study.sit_to_stand}


def outlook_by_gravity(result, gravities: tuple[str, ...] = ("rests", "constant"), *,
                       method: str = "vqf", trials: list[str] | None = None) -> dict[str, dict[str, OutlookTrial]]:
    """:func:`outlook` under each gravity model, keyed by model and then by trial: each trial's
    file read and its filter run once for all the models (the trials equal :func:`outlook`'s).
    ``trials`` (names, in the study's order) limits it to those, e.g. the trials a report
    shows (``result.featured_trials()``); default every sit-to-stand trial.

    Examples
    --------
    >>> from imubio import pipeline
    >>> from imubio.study import load_study
    >>> result = pipeline.run(load_study())
    >>> both = outlook_by_gravity(result)
    >>> both["constant"]["sts_natural_1"].metrics() == outlook(result, gravity="constant")["sts_natural_1"].metrics()
    True
    """
    names = [rec.name for rec in result.study.sit_to_stand]
    unknown = sorted(set(trials or ()) - set(names))
    if unknown:
        raise StudyError(f"no sit-to-stand trial {', '.join(map(repr, unknown))} in the study; "
                         f"it has {', '.join(names)}")
    per_trial = {name: _outlook_trials(result, name, method, tuple(gravities))
                 for name in names if trials is None or name in trials}
    return {g: {name: trials[g] for name, trials in per_trial.items()} for g in gravities}


def outlook_table(trials: dict[str, OutlookTrial]) -> pd.DataFrame:
    """One row per trial: :meth:`OutlookTrial.metrics` (inclination in °, COM in m)."""
    import pandas as pd  # pandas only for the table (the filters run without it)

    return pd.DataFrame({n: t.metrics() for n, t in trials.items()}).T.rename_axis("trial")
