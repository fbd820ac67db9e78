"""Each segment of a joint from its IMU alone, and the two IMUs' headings made to agree (steps 1 and 2
of :mod:`imubio.chains.joint_imu`, whose notes say what each heading costs).

A segment's orientation through the 6-D VQF filter and R_B_S (:func:`imu_segment_orientation`); the
still start of a trial (:func:`still_start`); the markerless headings' parts: the flexion axis from
the two gyros (:func:`flexion_axis`, :func:`flexion_axis_turn`) and the joint centre from the two
sensors (:func:`joint_centre`). Importable from :mod:`imubio.chains.joint_imu` too.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from imubio import hinge_axis, rotations, signals
from imubio.chains.orientation import heading_offset, orientation_vqf
from imubio.errors import DegenerateInputError

#: The leading samples where both segments turn slower than this are the still start [°/s].
STILL_OMEGA_DPS = 10.0
#: Samples before the first one above ``STILL_OMEGA_DPS`` left out of the still start [s].
STILL_MARGIN_S = 0.2
#: The still start must last at least this long [s].
STILL_MIN_S = 0.5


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
    if flags is None:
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
    if flags is not None:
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
