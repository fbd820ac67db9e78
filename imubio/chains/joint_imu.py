"""Joint angles from two IMUs against the markers: one study per sensor, one joint.

Two single-sensor studies of the same session (the proximal segment's, e.g. the thigh's
``study.toml``, and the distal one's, e.g. ``study_shank.toml``, naming the same trials)
each run through their chain (:func:`imubio.chains.pipeline.run` or :func:`imubio.chains.motion.run`);
their results answer the same calls (:class:`imubio.contract.ChainResult`), which is all
this module uses. Per trial:

1. **Each segment from its IMU alone.** The calibrated IMU (``imu_in_si``: ω_S, f_S on the
   optical clock, nothing bridged) goes through the outlook's 6-D filter
   (:func:`imubio.chains.orientation.orientation_vqf`), and into its segment by the study's
   R_B_S: ``R_E_B = R_E_S · R_B_Sᵀ``. Each filter's earth frame E has z up and a heading of
   its own, unknown.
2. **Headings made to agree.** The two filters' headings differ by an unknown turn about
   the vertical; joint angles need it (a common turn of both segments changes no joint
   angle, so only the relative heading matters). Over the still start of the trial
   (:func:`still_start`), the distal segment's IMU orientation is turned about the vertical
   by one constant:

   * ``heading="markers"`` (the default, for validation): so that its heading relative
     to the proximal segment is the markers' one — each IMU segment's heading offset
     against its marker segment (:func:`imubio.chains.orientation.heading_offset`, circular
     mean over the still start), and the difference applied. It costs a marker frame at
     the start of each trial, and nothing in accuracy beyond the markers' own noise there.
   * ``heading="parallel_axes"`` (no markers): so that the two segments' medio-lateral
     axes z_B, projected on the horizontal plane, are parallel over the still start. It
     costs the joint's true axial rotation (and part of its ab/adduction) at the start:
     whatever the knee's internal rotation is in the seated start, it is taken as zero,
     and the angles carry that bias through the trial; flexion is barely touched, as it
     is about the (horizontal) medio-lateral axis itself.
   * ``heading="flexion_axis"`` (no markers): so that the joint's flexion axis, identified from
     the two gyros during the trial (:func:`flexion_axis`, :func:`imubio.hinge_axis.hinge_axes`;
     Seel, Raisch and Schauer 2014, *IMU-based joint angle measurement for gait analysis*,
     Sensors 14:6891), is one line in space: first pointed the same way from both segments
     over the still start (:func:`flexion_axis_turn`), then the turn and both axes refined
     together over the trial up to any gyro's rail (:func:`imubio.hinge_axis.hinge_heading`).
     The axis is a physical line, wherever the segments' frames put their own axes, so the
     seated rotation is not assumed. It needs the trial to move the joint, and it costs what
     the movement leaves undetermined: a shank that stays near vertical (8–24° on the twin's
     rises) turns its axis about its own long axis almost as the heading does, so the turn is
     off by 0.02–2.4° on the twin's natural rises (docs/joint_angles.md); and the twin's knee is
     no hinge (its axial rotation moves by 5–8° through a rise).
   * ``heading="joint_centre"`` (no markers): so that the knee's centre, one point of both
     segments, accelerates alike seen from either IMU (:func:`joint_centre`,
     :func:`imubio.hinge_axis.centre_heading`; Seel, Raisch and Schauer 2014's second constraint):
     the centre from each sensor and the turn fitted together over the trial up to any gyro's rail,
     from the accelerometers and gyros low-passed at :data:`CENTRE_CUTOFF_HZ`, each sensor's
     orientation its gyro integrated from the still start's inclination. It assumes a joint
     with a fixed centre, not a hinge, so the knee's coupled axial rotation costs it nothing; it
     needs the centre to accelerate horizontally (the knee goes forward and back in a
     sit-to-stand). On the twin's natural rises the turn is off the markers' by 0.1–0.7°.

3. **Joint angles** by the ISB JCS (:func:`imubio.joints.joint_angles`) from the two IMU
   segments and from the two marker segments (``segment_pose``), on the proximal
   study's marker samples (the IMU orientations resampled there), compared over the
   samples where both are finite, 0.5 s edges left out: RMSE and Pearson r per angle,
   the peak flexion of each; across trials, Bland–Altman of the peak flexion.

Arrays are time-first; angles in degrees. Nothing here writes files.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from imubio import hinge_axis, joints, metrics, rotations, signals
from imubio.chains.orientation import heading_offset, orientation_vqf, remove_heading_offset
from imubio.errors import AnatomyWarning, DataQualityWarning, DegenerateInputError, StudyError

__all__ = ["HEADINGS", "JointTrial", "imu_segment_orientation", "still_start", "flexion_axis",
           "flexion_axis_turn", "joint_centre", "compare_joint_trial",
           "compare_joint", "joint_table", "peak_flexion_agreement", "compare_session", "unclipped",
           "joint_figures"]

#: How the two IMUs' headings are made to agree (module notes).
HEADINGS = ("markers", "parallel_axes", "flexion_axis", "joint_centre")
#: The leading samples where both segments turn slower than this are the still start [°/s].
STILL_OMEGA_DPS = 10.0
#: Samples before the first one above ``STILL_OMEGA_DPS`` left out of the still start [s].
STILL_MARGIN_S = 0.2
#: The still start must last at least this long [s].
STILL_MIN_S = 0.5
#: Samples at each end of a trial left out of the comparison [s] (as imubio.comparison).
EDGE_S = 0.5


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


def imu_segment_orientation(result, name: str, *, offline: bool = False
                            ) -> tuple[np.ndarray, float, np.ndarray]:
    """A segment's orientation from its IMU alone, through the 6-D VQF filter and R_B_S.

    Parameters
    ----------
    result : imubio.contract.ChainResult
        A chain's result on the segment's study.
    name : str
        A trial of the study.
    offline : bool
        VQF's acausal variant instead of the real-time filter.

    Returns
    -------
    time : ndarray, shape (N,) — the IMU's samples on the optical clock [s]
    fs : float — the IMU's rate [Hz]
    R_E_B : ndarray, shape (N, 3, 3) — the segment frame B in the filter's earth frame E
        (z up, heading the filter's own)
    """
    time, fs, q_E_B = _imu_segment_quat(result, name, offline=offline)
    return time, fs, rotations.matrix_from_quat(q_E_B)


def _imu_segment_quat(result, name: str, *, offline: bool = False):
    """:func:`imu_segment_orientation` as unit quaternions q_E_B = q_E_S ⊗ q_B_S* (N, 4)."""
    time, fs, omega_S, f_S = result.imu_in_si(name)
    q_E_S = orientation_vqf(omega_S, f_S, fs, offline=offline)
    q_B_S = rotations.quat_from_matrix(np.asarray(result.R_B_S_of(name), float))
    return time, fs, rotations.quat_multiply(q_E_S, rotations.quat_conjugate(q_B_S))


#: Knee flexion from the markers below this [°] in a twentieth of a trial: no knee does it (it
#: hyperextends by 10–15° at most); the segment frames are built from wrong landmarks.
KNEE_FLEXION_FLOOR_DEG = -30.0


def _knee_plausible(name: str, flexion_deg: np.ndarray, thigh, shank) -> None:
    """Warn when the markers' knee flexion is impossible: the thigh's or shank's landmarks swapped
    (condyles for malleoli, proximal for distal) or a side given wrongly make it read −80° and more."""
    finite = flexion_deg[np.isfinite(flexion_deg)]
    if finite.size < 20:
        return
    low = float(np.percentile(finite, 5))
    if low < KNEE_FLEXION_FLOOR_DEG:
        warnings.warn(
            f"trial {name!r}: the knee's flexion from the markers reads {low:.0f}° or less in a twentieth of the "
            f"trial (median {float(np.median(finite)):.0f}°), where a knee hyperextends by 10–15° at most: a "
            f"segment's landmarks are swapped (the shank's condyles and malleoli: segment.landmarks of "
            f"{shank.name!r}; the thigh's proximal and distal markers) or segment.side is wrong "
            f"({thigh.name!r}: {thigh.side}, {shank.name!r}: {shank.side}); its angles are not to be trusted",
            AnatomyWarning, stacklevel=3)


def _gyro_rate_dps(result, name: str, time: np.ndarray) -> np.ndarray:
    """|ω| of the calibrated gyro of trial ``name`` [°/s], the largest within each interval
    of ``time`` (the marker samples, on the optical clock), so that no brief motion between
    two marker samples is missed at any pair of rates; NaN outside the IMU's recording."""
    t_imu, _, omega_S, _ = result.imu_in_si(name)
    rate = np.degrees(np.linalg.norm(omega_S, axis=1))
    first = np.searchsorted(t_imu, time)        # the first IMU sample of each marker interval
    inside = first < len(rate)
    out = np.full(len(time), np.nan)
    if inside.any():
        out[inside] = np.maximum.reduceat(rate, first[inside])
    return out


def still_start(time: np.ndarray, omega_dps: np.ndarray, name: str = "trial") -> slice:
    """The leading samples where every segment is still: before the first sample where any
    of the given rates exceeds :data:`STILL_OMEGA_DPS`, less :data:`STILL_MARGIN_S`.

    Parameters
    ----------
    time : ndarray, shape (N,) [s]
    omega_dps : ndarray, shape (N, K) — |ω| of each of K segments [°/s]; NaN counts as still
    name : str — the trial, for the error

    Raises
    ------
    DegenerateInputError
        The still start is shorter than :data:`STILL_MIN_S`.

    Examples
    --------
    >>> import numpy as np
    >>> time = np.arange(500) / 100.0
    >>> omega = np.zeros((500, 2))
    >>> omega[250:, 1] = 40.0          # the shank starts moving at 2.5 s
    >>> still_start(time, omega)       # up to 0.2 s before that
    slice(0, 230, None)
    """
    moving = np.nan_to_num(np.asarray(omega_dps, float)).max(axis=1) > STILL_OMEGA_DPS
    first = int(np.argmax(moving)) if moving.any() else len(time)
    stop = int(np.searchsorted(time, time[min(first, len(time) - 1)] - STILL_MARGIN_S))
    if first == len(time):
        stop = len(time)
    if stop < 2 or time[stop - 1] - time[0] < STILL_MIN_S:
        held = float(time[max(stop - 1, 0)] - time[0])
        raise DegenerateInputError(
            f"trial {name!r}: the segments are still for only {held:.2f} s at the start (both below "
            f"{STILL_OMEGA_DPS:g} °/s); matching the two IMUs' headings needs at least "
            f"{STILL_MIN_S:g} s of stillness before the movement: record a still start")
    return slice(0, stop)


def _on(time_from, R, time_to):
    """Orientations R (N, 3, 3) at time_from resampled onto time_to (quaternion spline)."""
    return _on_quat(time_from, rotations.quat_from_matrix(R), time_to)


def _on_quat(time_from, q, time_to):
    """Orientations as quaternions q (N, 4) at time_from, as matrices on time_to (quaternion spline)."""
    q = signals.resample(time_from, rotations.quat_unwrap(q), time_to)
    with np.errstate(invalid="ignore"):
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
    out = np.full((len(time_to), 3, 3), np.nan)
    ok = np.isfinite(q).all(axis=1)
    out[ok] = rotations.matrix_from_quat(q[ok])
    return out


def _saturated_on(result, name, t_imu, time):
    """The chain's rail flags of trial ``name`` (IMU samples, at ``t_imu`` on the optical
    clock) on ``time``: a sample is flagged when a flagged IMU sample lies within one
    IMU interval. All False when the chain keeps no flags."""
    flags = result.rail_flags(name)
    if flags is None or len(flags) != len(t_imu):
        return np.zeros(len(time), bool)
    near = np.interp(time, t_imu, np.asarray(flags, float), left=0.0, right=0.0)
    return near > 0


def _heading(R_E_Ba, R_E_Bb, mask):
    """The circular-mean heading of b's frame against a's over mask [rad] (their error
    quaternion's turn about the vertical)."""
    qa = rotations.quat_from_matrix(R_E_Ba[mask])
    qb = rotations.quat_from_matrix(R_E_Bb[mask])
    return heading_offset(qa, qb)


def _parallel_axes_turn(R_E_Bp, R_E_Bd, mask):
    """The turn about the vertical [rad] that makes D's z axis, on the horizontal plane,
    parallel to P's (circular mean over mask)."""
    return _horizontal_turn(R_E_Bp[mask][:, :, 2], R_E_Bd[mask][:, :, 2], "the medio-lateral axes",
                            "parallel_axes")


def _horizontal_turn(a_E, b_E, what: str, heading: str) -> float:
    """The turn about the vertical [rad] that makes the directions b_E (M, 3), on the horizontal
    plane, parallel to a_E (M, 3): the circular mean over the samples where both are within 60°
    of the horizontal (nearer the vertical their heading is ill-defined)."""
    a, b = a_E[:, :2], b_E[:, :2]
    ang = np.arctan2(a[:, 1], a[:, 0]) - np.arctan2(b[:, 1], b[:, 0])
    horizontal = np.minimum(np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1))
    if not (horizontal > 0.5).any():
        raise DegenerateInputError(f"{what} are not near horizontal at the still start; "
                                   f"{heading!r} cannot match the headings there: use heading='markers'")
    return float(np.angle(np.mean(np.exp(1j * ang[horizontal > 0.5]))))


#: Samples within this of a rail flag are left out of the flexion axis's fit [s]: the clipped
#: rate breaks the hinge constraint, and the filters' edges smear it.
RAIL_GUARD_S = 0.02


def _gyro_on(result, name: str, time: np.ndarray) -> np.ndarray:
    """The calibrated gyro of trial ``name`` (ω_S, (N, 3) [rad/s]) on ``time`` (optical clock),
    linear between IMU samples; NaN outside the recording and within :data:`RAIL_GUARD_S` of the
    chain's rail flags (where it keeps them)."""
    t_imu, fs, omega_S, _ = result.imu_in_si(name)
    omega_S = np.array(omega_S, float)
    flags = result.rail_flags(name)
    if flags is not None and len(flags) == len(t_imu):
        guard = int(np.ceil(RAIL_GUARD_S * fs))
        near = np.convolve(np.asarray(flags, float), np.ones(2 * guard + 1), mode="same") > 0
        omega_S[near] = np.nan
    return np.column_stack([np.interp(time, t_imu, omega_S[:, k], left=np.nan, right=np.nan) for k in range(3)])


def flexion_axis(proximal, distal, name: str) -> hinge_axis.HingeAxes:
    """The joint's flexion axis in each sensor's frame from the two gyros over trial ``name``
    (:func:`imubio.hinge_axis.hinge_axes`; Seel, Raisch and Schauer 2014, Sensors 14:6891).

    The fit uses the proximal IMU's samples where either segment moves (|ω| above
    :data:`STILL_OMEGA_DPS`: still samples carry only the gyros' noise), the distal gyro
    interpolated onto them, samples near a rail left out. It starts from each segment's
    medio-lateral axis carried into its sensor by R_B_S, and each axis found is pointed the
    same way (to the subject's right, +z of the segment frames).

    Parameters
    ----------
    proximal, distal : imubio.contract.ChainResult
        The chains' results on the two segments' studies; both name the trial ``name``.
    name : str

    Returns
    -------
    imubio.hinge_axis.HingeAxes
        ``j1_S1`` in the proximal sensor's frame, ``j2_S2`` in the distal one's (unit).

    Raises
    ------
    DegenerateInputError
        The trial does not move the joint enough to determine the axis.
    """
    t_imu = np.asarray(proximal.imu_in_si(name)[0], float)
    omega_p, omega_d = _gyro_on(proximal, name, t_imu), _gyro_on(distal, name, t_imu)
    fastest = np.fmax(np.linalg.norm(omega_p, axis=1), np.linalg.norm(omega_d, axis=1))
    moving = np.degrees(np.nan_to_num(fastest)) > STILL_OMEGA_DPS
    if moving.sum() < hinge_axis.MIN_SAMPLES:
        raise DegenerateInputError(f"trial {name!r}: the segments move (above {STILL_OMEGA_DPS:g} °/s) in only "
                                   f"{int(moving.sum())} IMU samples; heading='flexion_axis' identifies the "
                                   "joint's axis from its movement: use a trial that moves the joint, or "
                                   "heading='markers'")
    medio_lateral = [np.asarray(res.R_B_S_of(name), float).T @ [0.0, 0.0, 1.0] for res in (proximal, distal)]
    try:
        fit = hinge_axis.hinge_axes(omega_p[moving], omega_d[moving], guess1_S1=medio_lateral[0],
                                    guess2_S2=medio_lateral[1])
    except DegenerateInputError as err:
        raise DegenerateInputError(f"trial {name!r}: {err}") from None
    j1 = hinge_axis.point_along(fit.j1_S1, medio_lateral[0])
    j2 = hinge_axis.point_along(fit.j2_S2, medio_lateral[1])
    return hinge_axis.HingeAxes(j1, j2, fit.rms_residual, fit.n_samples, fit.steps)


def flexion_axis_turn(R_E_Bp, R_E_Bd, j1_Bp, j2_Bd, mask) -> float:
    """The turn about the vertical [rad] that makes the flexion axis seen from the distal
    segment point, on the horizontal plane, as seen from the proximal one (circular mean over
    ``mask``): the heading of ``heading="flexion_axis"``.

    Parameters
    ----------
    R_E_Bp, R_E_Bd : ndarray, shape (N, 3, 3) — the two IMU segments in their filters' earth frames
    j1_Bp, j2_Bd : ndarray, shape (3,) — the flexion axis in each segment's frame
        (``R_B_S @ j`` of :func:`flexion_axis`'s axes)
    mask : ndarray of bool, shape (N,) — the samples to match over (the still start)

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> R_p = np.eye(3)[None]
    >>> R_d = Rotation.from_euler("z", [[30.0]], degrees=True).as_matrix()  # the shank's filter 30° off
    >>> round(float(np.degrees(flexion_axis_turn(R_p, R_d, [1.0, 0, 0], [1.0, 0, 0], [True]))), 6)
    -30.0
    """
    mask = np.asarray(mask, bool)
    a = np.asarray(R_E_Bp, float)[mask] @ np.asarray(j1_Bp, float)
    b = np.asarray(R_E_Bd, float)[mask] @ np.asarray(j2_Bd, float)
    return _horizontal_turn(a, b, "the flexion axis's directions", "flexion_axis")


def _flexion_axis_heading(proximal, distal, name, R_E_Bp, R_E_Bd, still_mask, saturated
                          ) -> hinge_axis.HingeHeading:
    """``heading="flexion_axis"``: the axes from the gyros (:func:`flexion_axis`), the heading
    that points them one way over the still start (:func:`flexion_axis_turn`), both refined over
    the trial by :func:`imubio.hinge_axis.hinge_heading`. The refinement stops at the first rail:
    after a clipped rate the filter's orientation is off by what the rail cut."""
    axes = flexion_axis(proximal, distal, name)
    j1_Bp = np.asarray(proximal.R_B_S_of(name), float) @ axes.j1_S1
    j2_Bd = np.asarray(distal.R_B_S_of(name), float) @ axes.j2_S2
    finite = np.isfinite(R_E_Bp).all(axis=(1, 2)) & np.isfinite(R_E_Bd).all(axis=(1, 2))
    start = flexion_axis_turn(R_E_Bp, R_E_Bd, j1_Bp, j2_Bd, still_mask & finite)
    before_rail = np.cumsum(saturated) == 0
    try:
        fit = hinge_axis.hinge_heading(R_E_Bp[finite & before_rail], R_E_Bd[finite & before_rail], j1_Bp, j2_Bd,
                                       turn_rad=start)
    except DegenerateInputError as err:
        raise DegenerateInputError(f"trial {name!r}: {err}; heading='flexion_axis' needs the joint to move "
                                   "before any gyro clips: use heading='markers'") from None
    right = [0.0, 0.0, 1.0]                   # both axes to the subject's right, as z of the segment frames
    return hinge_axis.HingeHeading(hinge_axis.point_along(fit.j1_B1, right), hinge_axis.point_along(fit.j2_B2, right),
                                   fit.turn_rad, fit.turn_sd_rad, fit.rms_residual_rad)


#: The rates and forces are low-passed here before ω̇ is taken for the joint centre's heading [Hz]:
#: a sit-to-stand's movement lies below 3 Hz, and differentiating the gyro amplifies its noise.
CENTRE_CUTOFF_HZ = 6.0


def _centre_signals(result, name: str, t_ref: np.ndarray):
    """Trial ``name``'s calibrated f_S, ω_S and ω̇_S low-passed at :data:`CENTRE_CUTOFF_HZ` on the
    sensor's own samples, then linear on ``t_ref`` (optical clock), each (N, 3); NaN outside the
    recording and within :data:`RAIL_GUARD_S` of a rail flag."""
    t_imu, fs, omega_S, f_S = result.imu_in_si(name)
    cutoff = min(CENTRE_CUTOFF_HZ, 0.4 * fs)
    omega_lp = signals.lowpass(np.asarray(omega_S, float), fs, cutoff)
    out = [signals.lowpass(np.asarray(f_S, float), fs, cutoff), omega_lp, signals.derivative(omega_lp, fs)]
    railed = ~np.isfinite(_gyro_on(result, name, np.asarray(t_imu, float))).all(axis=1)
    for x in out:
        x[railed] = np.nan
    return [np.column_stack([np.interp(t_ref, t_imu, x[:, k], left=np.nan, right=np.nan) for k in range(3)])
            for x in out]


def _strapdown_quat(omega_S: np.ndarray, f_S: np.ndarray, fs: float, still: np.ndarray) -> np.ndarray:
    """q_E'_S (N, 4): the gyro integrated from the still start's inclination (mean specific force over
    ``still``, heading zero), no accelerometer correction after it. Over a trial of seconds the
    calibrated gyro drifts by hundredths of a degree, where a 6-D filter's inclination is pulled by
    the movement's horizontal acceleration (its accelerometer correction), which the joint centre's
    heading would take for the knee's."""
    from scipy.spatial.transform import Rotation

    up_S = np.mean(f_S[still], axis=0)
    q = np.empty((len(omega_S), 4))
    q[0] = Rotation.align_vectors([[0.0, 0.0, 1.0]], [up_S])[0].as_quat(scalar_first=True)
    q[1:] = Rotation.from_rotvec(0.5 * (omega_S[1:] + omega_S[:-1]) / fs).as_quat(scalar_first=True)
    step = 1                                  # prefix products q₀ ⊗ s₁ ⊗ … ⊗ s_k, log₂ N vectorised steps
    while step < len(q):
        q[step:] = rotations.quat_multiply(q[:-step].copy(), q[step:])
        step *= 2
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _heading_between(R_E_S: np.ndarray, R_F_S: np.ndarray) -> float:
    """The turn h about the vertical with R_E_S ≈ R_z(h) R_F_S (two z-up earth frames E and F of one
    sensor), circular mean over the samples [rad]."""
    M = R_E_S @ np.swapaxes(R_F_S, 1, 2)
    return float(np.angle(np.mean(np.exp(1j * np.arctan2(M[:, 1, 0], M[:, 0, 0])))))


def joint_centre(proximal, distal, name: str, q_E_Bp=None, q_E_Bd=None) -> hinge_axis.CentreHeading:
    """The heading between the two IMUs' earth frames from the joint's centre, which both sensors'
    accelerometers see accelerate alike (:func:`imubio.hinge_axis.centre_heading`; Seel, Raisch and
    Schauer 2014): the heading of ``heading="joint_centre"``.

    The fit uses the proximal IMU's samples where either segment moves (|ω| above
    :data:`STILL_OMEGA_DPS`) up to the first rail flag of either gyro, the rates and forces
    low-passed at :data:`CENTRE_CUTOFF_HZ`, the distal ones interpolated onto the proximal samples.
    Each sensor's orientation there is its gyro integrated from the still start's inclination (a
    6-D filter's inclination follows the movement's acceleration a little, which biases the turn by
    up to 1.3° on small twins); the turn found is then carried to the 6-D filters' earth frames
    the joint angles use (their heading against the integrated one, over the same samples).

    Parameters
    ----------
    proximal, distal : imubio.contract.ChainResult
        The chains' results on the two segments' studies; both name the trial ``name``.
    name : str
    q_E_Bp, q_E_Bd : tuple (time, fs, q_E_B), optional
        Each segment's 6-D filter orientation (:func:`imu_segment_orientation`, as quaternions),
        when already at hand.

    Returns
    -------
    imubio.hinge_axis.CentreHeading
        The knee's centre from each sensor (in its frame S) and δ between the 6-D filters' earth
        frames: R_E1 = R_z(δ) R_E2.

    Raises
    ------
    DegenerateInputError
        No still start, or the trial does not move the joint enough before any gyro clips.
    """
    import dataclasses

    t_ref = np.asarray(proximal.imu_in_si(name)[0], float)
    (f1, w1, wd1), (f2, w2, wd2) = _centre_signals(proximal, name, t_ref), _centre_signals(distal, name, t_ref)
    rates = np.degrees(np.column_stack([np.linalg.norm(w1, axis=1), np.linalg.norm(w2, axis=1)]))
    still_end = t_ref[still_start(t_ref, rates, name).stop - 1]
    moving = np.nan_to_num(rates).max(axis=1) > STILL_OMEGA_DPS
    railed = _saturated_on(proximal, name, t_ref, t_ref) | _saturated_on(distal, name, distal.imu_in_si(name)[0], t_ref)
    use = moving & (np.cumsum(railed) == 0) & (t_ref > still_end)
    if use.sum() < hinge_axis.MIN_SAMPLES:
        raise DegenerateInputError(f"trial {name!r}: the segments move (above {STILL_OMEGA_DPS:g} °/s) before any gyro "
                                   f"clips in only {int(use.sum())} IMU samples; heading='joint_centre' finds the "
                                   "heading from the joint's movement: use a trial that moves the joint, or "
                                   "heading='markers'")
    integrated, filtered = [], []
    for res, pose in ((proximal, q_E_Bp), (distal, q_E_Bd)):
        t, fs, omega_S, f_S = res.imu_in_si(name)
        q_F_S = _strapdown_quat(np.asarray(omega_S, float), np.asarray(f_S, float), fs, np.asarray(t) <= still_end)
        integrated.append(_on_quat(t, q_F_S, t_ref[use]))
        t, _, q = pose if pose is not None else _imu_segment_quat(res, name)
        filtered.append(_on_quat(t, q, t_ref[use]) @ np.asarray(res.R_B_S_of(name), float))
    try:
        fit = hinge_axis.centre_heading(integrated[0], f1[use], w1[use], wd1[use],
                                        integrated[1], f2[use], w2[use], wd2[use])
    except DegenerateInputError as err:
        raise DegenerateInputError(f"trial {name!r}: {err}; heading='joint_centre' needs the joint to move "
                                   "before any gyro clips: use heading='markers'") from None
    # E1 = Rz(h1) F1 = Rz(h1) Rz(δ') F2 = Rz(h1 + δ' − h2) E2
    h1, h2 = (_heading_between(filtered[k], integrated[k]) for k in (0, 1))
    return dataclasses.replace(fit, turn_rad=float(np.angle(np.exp(1j * (fit.turn_rad + h1 - h2)))))


def compare_joint_trial(proximal, distal, name: str, *, joint: str = "knee", heading: str = "markers",
                        offline: bool = False) -> JointTrial:
    """Joint angles of one trial from the two IMUs against the markers (module notes).

    Parameters
    ----------
    proximal, distal : imubio.contract.ChainResult
        The chains' results on the proximal and the distal segment's study of the same
        session (e.g. thigh and shank for the knee); both name the trial ``name``.
    name : str
    joint : {"knee", "hip", "ankle"}
    heading : {"markers", "parallel_axes", "flexion_axis", "joint_centre"}
        How the two IMUs' headings are made to agree (:data:`HEADINGS`, module notes).
    offline : bool
        VQF's acausal variant.

    Returns
    -------
    JointTrial
    """
    if heading not in HEADINGS:
        raise DegenerateInputError(f"heading is {heading!r}; expected one of {', '.join(HEADINGS)}")
    for res, which in ((proximal, "proximal"), (distal, "distal")):
        if name not in res.trial_names:
            raise StudyError(f"trial {name!r} is not in the {which} study ({res.study.path}); it has "
                             f"{', '.join(res.trial_names)}. The two studies must name the same trials")
    side_p, side_d = proximal.study.segment.side, distal.study.segment.side
    if side_p != side_d:
        raise StudyError(f"the proximal study's segment ({proximal.study.segment.name}, {proximal.study.path}) is "
                         f"on the {side_p} side and the distal one's ({distal.study.segment.name}, "
                         f"{distal.study.path}) on the {side_d}; a joint joins two segments of one side: correct "
                         "segment.side of the wrong one, or compare the studies of one leg")
    time, _, R_G_Bp = proximal.segment_pose(name)
    time_d, _, R_G_Bd = distal.segment_pose(name)
    if len(time_d) != len(time) or not np.allclose(time_d, time, atol=1e-9):
        R_G_Bd = _on(time_d, R_G_Bd, time)
    t_p, _, q_E_Bp = _imu_segment_quat(proximal, name, offline=offline)
    t_d, _, q_E_Bd = _imu_segment_quat(distal, name, offline=offline)
    R_E_Bp, R_E_Bd = _on_quat(t_p, q_E_Bp, time), _on_quat(t_d, q_E_Bd, time)
    # the still start from both gyros' |ω| on the marker samples: the gyros, not the filter's
    # orientation, whose start-up transient reads tens of °/s while the segments are still
    rates = [_gyro_rate_dps(res, name, time) for res in (proximal, distal)]
    still = still_start(time, np.column_stack(rates), name)
    mask = np.zeros(len(time), bool)
    mask[still] = True
    saturated = _saturated_on(proximal, name, t_p, time) | _saturated_on(distal, name, t_d, time)
    if heading == "markers":
        ok = mask & np.isfinite(R_G_Bp).all(axis=(1, 2)) & np.isfinite(R_G_Bd).all(axis=(1, 2))
        ok &= np.isfinite(R_E_Bp).all(axis=(1, 2)) & np.isfinite(R_E_Bd).all(axis=(1, 2))
        if not ok.any():
            raise DegenerateInputError(f"trial {name!r}: no marker frame of both segments in the still "
                                       "start; heading='markers' needs them there")
        # each IMU segment's heading against its marker segment; the distal one turned by
        # the difference, so that the relative heading is the markers'
        turn = _heading(R_E_Bd, R_G_Bd, ok) - _heading(R_E_Bp, R_G_Bp, ok)
    elif heading == "parallel_axes":
        ok = mask & np.isfinite(R_E_Bp).all(axis=(1, 2)) & np.isfinite(R_E_Bd).all(axis=(1, 2))
        turn = -_parallel_axes_turn(R_E_Bp, R_E_Bd, ok)
    elif heading == "flexion_axis":
        fit = _flexion_axis_heading(proximal, distal, name, R_E_Bp, R_E_Bd, mask, saturated)
        turn = -fit.turn_rad
    else:
        turn = -joint_centre(proximal, distal, name, (t_p, None, q_E_Bp), (t_d, None, q_E_Bd)).turn_rad
    q_Bd = rotations.quat_from_matrix(np.where(np.isfinite(R_E_Bd), R_E_Bd, np.eye(3)))
    R_E_Bd_turned = rotations.matrix_from_quat(remove_heading_offset(q_Bd, turn))
    R_E_Bd_turned[~np.isfinite(R_E_Bd).all(axis=(1, 2))] = np.nan
    side = side_p
    ang_imu = joints.joint_angles(R_E_Bp, R_E_Bd_turned, joint, side)
    ang_mk = joints.joint_angles(R_G_Bp, R_G_Bd, joint, side)
    if joint == "knee":
        _knee_plausible(name, ang_mk[:, 0], proximal.study.segment, distal.study.segment)
    used = np.isfinite(ang_imu).all(axis=1) & np.isfinite(ang_mk).all(axis=1)
    edge = time[0] + EDGE_S, time[-1] - EDGE_S
    used &= (time >= edge[0]) & (time <= edge[1])
    if used.sum() < 3:
        raise DegenerateInputError(f"trial {name!r}: fewer than 3 samples with joint angles from both "
                                   "the IMUs and the markers; nothing to compare")
    return JointTrial(name, joint, side, heading, time, ang_imu, ang_mk, used, still,
                      float(np.degrees(np.angle(np.exp(-1j * turn)))), saturated)


def compare_joint(proximal, distal, *, joint: str = "knee", heading: str = "markers",
                  offline: bool = False) -> dict[str, JointTrial]:
    """:func:`compare_joint_trial` for every trial of the proximal study, keyed by name."""
    return {n: compare_joint_trial(proximal, distal, n, joint=joint, heading=heading, offline=offline)
            for n in proximal.trial_names}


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


def compare_session(session, chains: dict, *, heading: str = "markers", offline: bool = False
                    ) -> dict[str, dict[str, JointTrial]]:
    """Every joint of a session (:class:`imubio.study.session.Session`) on every trial: by joint name,
    then trial. ``chains`` holds each sensor's chain result by sensor name. A trial that one
    sensor's chain lacks, or that cannot be compared (no still start, too few samples), is left
    out with a :class:`~imubio.errors.DataQualityWarning` naming the joint, the sensors and the
    trial; the other trials are compared.

    Raises
    ------
    StudyError
        The session lists no joints (a study of one sensor, or sensors without ``[[joints]]``).
    DegenerateInputError
        No trial of a joint could be compared (each trial's reason in the message).
    """
    if not session.joints:
        what = (f"lists the sensors {', '.join(session.sensors)} but no [[joints]]; add a [[joints]] "
                "table naming the joint and its proximal and distal sensors" if session.listed else
                "is a study of one sensor; joint angles need two sensors listed as [[sensors]] and a "
                "[[joints]] between them")
        raise StudyError(f"{session.path}: {what} (docs/sessions.md); notebook 09 compares joints")
    return {j.name: _session_joint(j, chains, heading=heading, offline=offline) for j in session.joints}


def _session_joint(spec, chains: dict, *, heading: str, offline: bool) -> dict[str, JointTrial]:
    """One joint of a session on every trial either sensor has: a trial one sensor lacks, or one
    that cannot be compared (no still start, too few samples), is warned about by name and left
    out, and the other trials are compared; an error only when no trial is left."""
    proximal, distal = chains[spec.proximal], chains[spec.distal]
    names = list(dict.fromkeys([*proximal.trial_names, *distal.trial_names]))
    trials, lost = {}, []
    for name in names:
        lacking = [s for s in (spec.proximal, spec.distal) if name not in chains[s].trial_names]
        if lacking:
            has = spec.distal if lacking[0] == spec.proximal else spec.proximal
            lost.append(f"trial {name!r} has no result from sensor {lacking[0]!r} (only from {has!r})")
            warnings.warn(f"{spec.name}: trial {name!r} has no result from sensor {lacking[0]!r}, only from "
                          f"{has!r}: its {spec.joint} angles are not compared, the other trials' are. Record the "
                          f"trial with both sensors, or see why sensor {lacking[0]!r}'s chain left it out",
                          DataQualityWarning, stacklevel=3)
            continue
        try:
            trials[name] = compare_joint_trial(proximal, distal, name, joint=spec.joint, heading=heading,
                                               offline=offline)
        except DegenerateInputError as err:
            lost.append(str(err))
            warnings.warn(f"{spec.name} (sensors {spec.proximal!r} and {spec.distal!r}): {err}; this trial's "
                          f"{spec.joint} angles are left out, the other trials' are compared",
                          DataQualityWarning, stacklevel=3)
    if not trials:
        raise DegenerateInputError(f"{spec.name}: no trial could be compared: {'; '.join(lost)}")
    return trials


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
