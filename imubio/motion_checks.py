"""Sanity checks of a trial aligned from motion: the gyro against the optical system.

The static-pose chain checks the IMU's units against gravity at rest, the channel order
against the turns of the static set, and the trials against each other
(:mod:`imubio.chains.checks`). A study aligned from motion has no static set, so the same
questions are asked of the one thing it has: the paired angular velocities. Their
magnitudes ``|ω|`` do not depend on R_B_S, so before any fit they tell

* whether the segment moves at all (R_B_S and the lag need turns);
* whether the two systems share a clock (time spans, a time column in ms read as s);
* the lag, over a window much wider than ``filters.max_delay_s`` (a lag outside it);
* the gyro's unit (|ω| of the gyro 57.3 times the optical one: °/s read as rad/s);
* whether the two files are of one recording at all (another trial's pose file, the
  other foot's IMU): no lag gives a match.

After the fit, the residual of ``R_B_S ω_S`` against ``ω_B`` tells quaternions read in
the wrong component order (|ω| is the same either way, since a permutation of the
components keeps |q̇|, but the axes are not: read the other way round, a rotation
fits), a left-handed gyro (two axes swapped or one flipped: no rotation maps it, a
reflection does), and the predicted error of R_B_S a motion too poor to determine it.

Every function takes plain values (names, paths, arrays on their own clocks, rates) and
raises :class:`~imubio.errors.StudyError` (a study key to fix),
:class:`~imubio.errors.DegenerateInputError` (data that cannot give the answer) or warns
:class:`~imubio.errors.DataQualityWarning`, each naming the trial and its files.
"""

from __future__ import annotations

import re
import warnings

import numpy as np

from imubio import kinematics, rotations
from imubio._rows import column_means, row_norms, row_squares, rows_finite, select_rows
from imubio.errors import DataQualityWarning, DegenerateInputError, ImubioError, StudyError
from imubio.units import LOCAL_GRAVITY, STANDARD_GRAVITY

#: |ω| below this [°/s] in 95 % of the samples: the segment does not turn.
STILL_DEG_S = 5.0
#: Correlation of the two |ω| above which they are taken to be one motion.
MATCH_R = 0.7
#: R_B_S predicted error [°] above which the trial is refused, and above which it is warned of.
REFUSE_ERROR_DEG, WARN_ERROR_DEG = 10.0, 2.0
_DEG = float(np.degrees(1.0))


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def _files(pose, imu) -> str:
    names = [str(p) for p in (pose, imu) if p is not None]
    if len(names) == 2 and names[0] == names[1]:
        names = names[:1]
    return " and ".join(names)


def _magnitude(w: np.ndarray) -> np.ndarray:
    return row_norms(np.asarray(w, float))


def imu_plausible(name: str, imu_file, f_S: np.ndarray, omega_S: np.ndarray, accel_units: str,
                  g: float = LOCAL_GRAVITY) -> None:
    """Refuse an accelerometer whose unit the data contradict; warn of a dead channel.

    A moving segment's specific force is gravity plus its own acceleration, so over a trial
    the median ``|f|`` lies near g (between g/2 and 2 g for walking, turning or rising):
    a median near 1 is the accelerometer in g read as m/s², near 96 the reverse.

    Parameters
    ----------
    name : str — the trial; imu_file : path — its IMU file
    f_S : ndarray, shape (N, 3) — specific force in S as converted [m/s²]
    omega_S : ndarray, shape (N, 3) — angular velocity in S as converted [rad/s]
    accel_units : str — what ``imu.accel_units`` says ("V": the characterisation's, not checked here)

    Raises
    ------
    StudyError
        The median |f| is far from g, naming the unit that would make it g.

    Warns
    -----
    DataQualityWarning
        A channel that does not change through the trial (dead or unplugged).
    """
    where = f"trial {name!r} ({imu_file})"
    dead = [f"{kind} {axis}" for kind, x in (("accelerometer", f_S), ("gyro", omega_S))
            for axis, column in zip("xyz", np.asarray(x, float).T, strict=True) if np.ptp(column) == 0]
    if dead:
        warnings.warn(f"{where}: IMU channel(s) {', '.join(dead)} do not change at all during the "
                      "trial (a dead or unplugged channel); its ω and force are wrong. Check the "
                      "sensor and its cable, or leave the trial out", DataQualityWarning, stacklevel=2)
    if accel_units == "V":
        return
    seen = float(np.median(row_norms(np.asarray(f_S, float))))
    if 0.5 * g <= seen <= 2.0 * g:
        return
    hint = ""
    for factor, unit in ((STANDARD_GRAVITY, "g"), (1 / STANDARD_GRAVITY, "m/s^2")):
        if unit != accel_units and 0.5 * g <= seen * factor <= 2.0 * g:
            hint = f": the values look like {unit}; set imu.accel_units = \"{unit}\" in the study file"
    raise StudyError(f"{where}: the accelerometer's median |f| over the trial is {_fmt(seen)} m/s² as "
                     f"imu.accel_units = {accel_units!r}; a moving segment feels about gravity, "
                     f"{g:g} m/s²{hint or ': check imu.accel_units and imu.accel_channels'}")


def lag_scan(t_ref: np.ndarray, m_ref: np.ndarray, t_imu: np.ndarray, m_imu: np.ndarray,
             lags: np.ndarray) -> np.ndarray:
    """Pearson r of ``m_ref(t)`` against ``m_imu(t + lag)`` for each lag (linear interpolation).

    Parameters
    ----------
    t_ref, m_ref : ndarray, shape (N,) — reference times [s] and a scalar signal (NaN: missing)
    t_imu, m_imu : ndarray, shape (M,) — the other system's times [s] and signal
    lags : ndarray, shape (K,) — lags to try [s]

    Returns
    -------
    ndarray, shape (K,) — r at each lag (NaN where fewer than 20 samples pair up)

    Examples
    --------
    >>> t = np.arange(1000) / 100.0
    >>> x = np.sin(2 * np.pi * 0.7 * t) ** 2
    >>> r = lag_scan(t, x, t + 0.05, x, np.array([0.0, 0.05, 0.1]))
    >>> int(np.argmax(r))
    1
    """
    ok_ref = np.isfinite(m_ref)
    t_ref, m_ref = t_ref[ok_ref], m_ref[ok_ref]
    ok_imu = np.isfinite(m_imu)
    t_imu, m_imu = t_imu[ok_imu], m_imu[ok_imu]
    out = np.full(len(lags), np.nan)
    if t_imu.size < 2 or t_ref.size < 20:
        return out
    for k, lag in enumerate(lags):
        inside = (t_ref + lag >= t_imu[0]) & (t_ref + lag <= t_imu[-1])
        if inside.sum() < 20:
            continue
        a, b = m_ref[inside], np.interp(t_ref[inside] + lag, t_imu, m_imu)
        sa, sb = a.std(), b.std()
        if sa > 0 and sb > 0:
            out[k] = float(np.mean((a - a.mean()) * (b - b.mean())) / (sa * sb))
    return out


def _lag_scan_uniform(t_ref, m_ref, t_imu, m_imu, lags) -> np.ndarray | None:
    """:func:`lag_scan` by cross-correlation, when the lags step by the reference's own
    sample interval and its clock is uniform; None otherwise.

    The gyro's |ω| is interpolated once, on the reference's grid extended by the lag window,
    so that the pair (i, k) is sample i of the reference against grid sample i + k; the
    per-lag sums of Pearson's r (pair counts, sums, squares and products over the valid
    pairs) are correlations of those two series (``scipy.signal.correlate``, by FFT). The
    same pairs and interpolated values as the loop, so the same r up to rounding
    (the grid's times differ from ``t_ref + lag`` by ~1e-15 s).
    """
    from scipy.fft import irfft, next_fast_len, rfft  # scipy.fft only for the FFT lag scan

    n, step = t_ref.size, float(lags[1] - lags[0]) if lags.size > 1 else 0.0
    if n < 20 or step <= 0 or not np.allclose(np.diff(lags), step, rtol=1e-9, atol=0):
        return None
    grid = t_ref[0] + np.arange(n) * step
    if np.abs(t_ref - grid).max() > 1e-6 * step:
        return None
    ok_imu = np.isfinite(m_imu)
    ti, mi = t_imu[ok_imu], m_imu[ok_imu]
    if ti.size < 2 or np.isfinite(m_ref).sum() < 20:
        return np.full(lags.size, np.nan)
    t_e = t_ref[0] + lags[0] + np.arange(n + lags.size - 1) * step
    b = np.interp(t_e, ti, mi)
    vb = (t_e >= ti[0]) & (t_e <= ti[-1])
    va = np.isfinite(m_ref)
    a0 = np.where(va, m_ref - np.mean(m_ref[va]), 0.0)
    b0 = np.where(vb, b - np.mean(b[vb]) if vb.any() else 0.0, 0.0)
    fa, fb = va.astype(float), vb.astype(float)
    # z[k] = sum_i x[i + k] y[i] for the six (x, y) pairs below, by FFT (a direct sum is 10x
    # slower here): each series transformed once, the six products inverted together
    size = next_fast_len(b.size + n - 1, real=True)
    X = rfft(np.stack([fb, b0, b0 * b0]), size, axis=1)
    Y = rfft(np.stack([fa, a0, a0 * a0])[:, ::-1], size, axis=1)
    pairs = [(0, 0), (0, 1), (0, 2), (1, 0), (2, 0), (1, 1)]
    z = irfft(np.stack([X[i] * Y[j] for i, j in pairs]), size, axis=1)[:, n - 1:b.size]
    cnt = np.rint(z[0])
    with np.errstate(invalid="ignore", divide="ignore"):
        sa, sb = z[1] / cnt, z[3] / cnt
        var_a = z[2] / cnt - sa * sa
        var_b = z[4] / cnt - sb * sb
        r = (z[5] / cnt - sa * sb) / np.sqrt(var_a * var_b)
    # a constant stretch has zero variance; by FFT it comes out as rounding noise instead
    flat = (var_a <= 1e-12 * np.mean(a0[va] ** 2)) | (var_b <= 1e-12 * np.mean(b0[vb] ** 2))
    return np.where((cnt >= 20) & ~flat, r, np.nan)


def _best(t_ref, m_ref, t_imu, m_imu, window_s: float, step_s: float):
    lags = np.arange(-window_s, window_s + 0.5 * step_s, step_s)
    r = _lag_scan_uniform(t_ref, m_ref, t_imu, m_imu, lags)
    if r is None:  # a clock that is not uniform, or lags coarser than the samples
        r = lag_scan(t_ref, m_ref, t_imu, m_imu, lags)
    if not np.isfinite(r).any():
        return 0.0, float("nan"), lags, r
    k = int(np.nanargmax(r))
    return float(lags[k]), float(r[k]), lags, r


def _omega_from_quaternions(q: np.ndarray, fs: float) -> np.ndarray:

    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return kinematics.angular_velocity(rotations.quat_unwrap(q), fs, frame="body")


def motion_matches(name: str, pose_file, imu_file, t_opt: np.ndarray, omega_B: np.ndarray,
                   fs_opt: float, t_imu: np.ndarray, omega_S: np.ndarray, max_lag_s: float) -> None:
    """Refuse a trial whose gyro and optical ω cannot be one motion, naming the likely cause.

    Parameters
    ----------
    name : str — the trial
    pose_file, imu_file : path or None — its optical and IMU files (for the message)
    t_opt : ndarray, shape (N,) — optical clock [s]
    omega_B : ndarray, shape (N, 3) — the segment's angular velocity from the optical
        system, in B [rad/s] (NaN in gaps)
    fs_opt : float — optical rate [Hz]
    t_imu : ndarray, shape (M,) — IMU clock [s]
    omega_S : ndarray, shape (M, 3) — the gyro's angular velocity in S [rad/s], as the
        study's ``imu.gyro_units`` made it
    max_lag_s : float — the lag search window ``filters.max_delay_s`` [s]

    Raises
    ------
    StudyError
        The time column in ms read as s, the gyro in °/s read as rad/s (or the reverse),
        a lag outside ``filters.max_delay_s``, or files that are not of one recording.
    DegenerateInputError
        No optical sample, clocks that do not overlap, or a segment that does not turn.
    """
    files = _files(pose_file, imu_file)
    where = f"trial {name!r} ({files})"
    t_opt, t_imu = np.asarray(t_opt, float), np.asarray(t_imu, float)
    m_ref, m_imu = _magnitude(omega_B), _magnitude(omega_S)
    if not np.isfinite(m_ref).any():
        raise DegenerateInputError(f"{where}: the optical system has no finite sample (the body or "
                                   f"its markers were never seen in {pose_file}); nothing to align")
    span_opt, span_imu = t_opt[-1] - t_opt[0], t_imu[-1] - t_imu[0]
    overlap = min(t_opt[-1], t_imu[-1]) - max(t_opt[0], t_imu[0])
    ratio = span_opt / span_imu if span_imu > 0 else np.inf
    for factor, unit in ((1e3, "ms"), (1e6, "us")):
        for r, which in ((ratio, "optical"), (1 / ratio, "IMU")):
            if abs(np.log(r / factor)) < np.log(1.5):
                key = "[optical.layout]" if which == "optical" else "[imu.layout]"
                raise StudyError(
                    f"{where}: the {which} time runs {_fmt(r)} times as long as the other "
                    f"system's ({_fmt(span_opt)} s optical, {_fmt(span_imu)} s IMU): its time "
                    f"column looks like {unit}, read as seconds; set time_unit = \"{unit}\" "
                    f"under {key} in the study file")
    if overlap < 0.5 * min(span_opt, span_imu):
        raise DegenerateInputError(
            f"{where}: the optical data cover {_fmt(t_opt[0])}–{_fmt(t_opt[-1])} s and the IMU "
            f"{_fmt(t_imu[0])}–{_fmt(t_imu[-1])} s: they overlap by less than half the recording; "
            "put both on one clock (or cut them to the same stretch)")
    still = [float(np.nanpercentile(m, 95)) * _DEG for m in (m_ref, m_imu)]
    if still[0] < STILL_DEG_S:
        raise DegenerateInputError(
            f"{where}: the segment hardly turns: |ω| from the optical system stays below "
            f"{_fmt(still[0])} °/s in 95 % of the samples (the gyro: {_fmt(still[1])} °/s); R_B_S and "
            "the lag come from turns of tens of °/s about more than one axis — is this a static "
            "recording listed as a trial?")
    window = float(min(max(1.0, 10.0 * max_lag_s), 0.25 * min(span_opt, span_imu)))
    step = max(1.0 / fs_opt, window / 400.0)
    lag, r, lags, rs = _best(t_opt, m_ref, t_imu, m_imu, window, step)
    if np.isfinite(r) and r >= MATCH_R:
        inside = np.abs(lags) <= max_lag_s
        gain = _gain(t_opt, m_ref, t_imu, m_imu, lag)
        for factor, given, other in ((_DEG, "rad/s", "deg/s"), (1 / _DEG, "deg/s", "rad/s")):
            if abs(np.log(gain / factor)) < np.log(1.2):
                raise StudyError(
                    f"{where}: the gyro reads {_fmt(gain)} times the optical |ω| (peak "
                    f"{_fmt(np.nanmax(m_imu) * _DEG)} °/s against {_fmt(np.nanmax(m_ref) * _DEG)} °/s): "
                    f"its values look like {other}, but imu.gyro_units says {given!r}; set "
                    f"imu.gyro_units = \"{other}\" in the study file")
        r_in = float(np.nanmax(rs[inside])) if np.isfinite(rs[inside]).any() else -1.0
        if abs(lag) > max_lag_s and r - r_in > 0.1:
            raise StudyError(
                f"{where}: the gyro's |ω| matches the optical one best {_fmt(lag * 1e3)} ms apart "
                f"(r = {r:.2f}; at most {r_in:.2f} within the lag search ±filters.max_delay_s = "
                f"±{max_lag_s:g} s): the lag is outside the search; set filters.max_delay_s to at "
                f"least {np.ceil(15.0 * abs(lag)) / 10:g} s in the study file (or put both on one clock)")
        return
    raise StudyError(
        f"{where}: the gyro's |ω| and the optical |ω| do not match at any lag within ±{_fmt(window)} s "
        f"(best r = {r:.2f}; one recording gives r > {MATCH_R}): the optical data and the IMU are "
        "not of one recording — check that the pose / C3D file is this trial's (not another "
        "trial's) and that the IMU is the one on this segment (not the other side's)")


def _gain(t_ref, m_ref, t_imu, m_imu, lag) -> float:
    ok = np.isfinite(m_ref) & (t_ref + lag >= t_imu[0]) & (t_ref + lag <= t_imu[-1])
    ok_imu = np.isfinite(m_imu)
    a = np.interp(t_ref[ok] + lag, t_imu[ok_imu], m_imu[ok_imu])
    b = m_ref[ok]
    return float(np.sum(a * b) / np.sum(b * b))


def _fit_rel(a: np.ndarray, b: np.ndarray) -> float:
    """RMS residual of the best rotation (offsets removed) mapping ``a`` onto ``b``, over rms |b|."""
    from scipy.spatial.transform import Rotation  # scipy.spatial only for this fit

    ok = rows_finite(a, b)
    a, b = select_rows(a, ok), select_rows(b, ok)
    a, b = a - column_means(a), b - column_means(b)
    rot, _ = Rotation.align_vectors(b, a)
    return float(np.sqrt(np.mean(row_squares(rot.apply(a) - b)) / np.mean(row_squares(b))))


def quaternion_order(name: str, pose_file, q_G_B: np.ndarray, fs_opt: float, omega_B: np.ndarray,
                     omega_S: np.ndarray, scalar_last: bool) -> None:
    """Refuse quaternions read in the other component order than the file's.

    Parameters
    ----------
    name : str — the trial; pose_file : path — its pose table
    q_G_B : ndarray, shape (N, 4) — the quaternions as read (scalar first after ``scalar_last``)
    fs_opt : float — optical rate [Hz]
    omega_B : ndarray, shape (N, 3) — ω_B from ``q_G_B`` [rad/s]
    omega_S : ndarray, shape (N, 3) — the gyro at the same instants (lag applied) [rad/s]
    scalar_last : bool — what ``optical.scalar_last`` says

    Raises
    ------
    StudyError
        Read the other way round, a rotation maps the gyro onto ω_B at least twice as well.
    """
    rel = _fit_rel(np.asarray(omega_S, float), np.asarray(omega_B, float))
    if rel < 0.2:
        return
    order = [1, 2, 3, 0] if scalar_last else [3, 0, 1, 2]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alt = _omega_from_quaternions(np.asarray(q_G_B, float)[:, order], fs_opt)
    rel_alt = _fit_rel(np.asarray(omega_S, float), alt)
    if rel_alt < 0.5 * rel:
        said, is_ = (("last (x, y, z, w)", "first (w, x, y, z)") if scalar_last
                     else ("first (w, x, y, z)", "last (x, y, z, w)"))
        raise StudyError(
            f"trial {name!r} ({pose_file}): the optical quaternions look stored scalar {is_}, but "
            f"optical.scalar_last says scalar {said}: read that way no rotation maps the gyro onto "
            f"the optical ω (residual {rel:.0%} of |ω|), read the other way one does ({rel_alt:.0%}); "
            f"set optical.scalar_last = {'false' if scalar_last else 'true'} in the study file")


def alignment_sound(name: str, pose_file, imu_file, omega_B: np.ndarray, omega_S: np.ndarray,
                    R_B_S: np.ndarray, predicted_error_deg: float) -> None:
    """Refuse or warn of a fitted R_B_S that the paired ω do not support.

    Parameters
    ----------
    name : str — the trial; pose_file, imu_file : path or None — its files
    omega_B : ndarray, shape (N, 3) — optical ω of B, in B [rad/s]
    omega_S : ndarray, shape (N, 3) — the gyro at the same instants (lag applied, offset
        removed), in S [rad/s]; both sides through the same low-pass
    R_B_S : ndarray, shape (3, 3) — the fit
    predicted_error_deg : float — its predicted error [°]

    Raises
    ------
    StudyError
        The gyro's axes are a left-handed set: a reflection fits where no rotation does.
    DegenerateInputError
        R_B_S is not determined by this motion (predicted error above 10°).

    Warns
    -----
    DataQualityWarning
        Predicted error above 2°, or the residual above 50 % of |ω| with no reflection to explain it.
    """
    where = f"trial {name!r} ({_files(pose_file, imu_file)})"
    b, a = np.asarray(omega_B, float), np.asarray(omega_S, float)
    ok = rows_finite(a, b)
    a, b = select_rows(a, ok), select_rows(b, ok)
    if len(a) < 20:
        return
    scale = float(np.sqrt(np.mean(row_squares(b))))
    rel = float(np.sqrt(np.mean(row_squares(a @ np.asarray(R_B_S).T - b)))) / scale
    if rel > 0.2:
        best = min(_fit_rel(a * (1 - 2 * flip), b) for flip in np.eye(3))
        if best < 0.5 * rel:
            raise StudyError(
                f"{where}: no rotation maps the gyro onto the optical ω (residual {rel:.0%} of |ω|), "
                f"but a reflection does ({best:.0%}): the gyro's axes are a left-handed set — two "
                "axes swapped or one flipped in imu.gyro_channels (or in the logger); list the "
                "channels as x, y, z of a right-handed frame, flipping a sign where the logger does")
    if rel > 0.5:
        warnings.warn(f"{where}: after alignment the gyro still differs from the optical ω by "
                      f"{rel:.0%} of |ω| (rms): R_B_S and the metrics are doubtful — check the "
                      "gyro's scale and the optical tracking", DataQualityWarning, stacklevel=2)
    if predicted_error_deg > REFUSE_ERROR_DEG:
        raise DegenerateInputError(
            f"{where}: the motion does not determine R_B_S (predicted error "
            f"{_fmt(predicted_error_deg)}°): the segment turns about too few axes, or too little "
            "above the noise; record turns about at least two axes")
    if predicted_error_deg > WARN_ERROR_DEG:
        warnings.warn(f"{where}: R_B_S is uncertain by {_fmt(predicted_error_deg)}° (predicted): "
                      "the motion turns little about one axis", DataQualityWarning, stacklevel=2)


#: The alignment's parameter names, and what a study calls them (or what to do instead).
_STUDY_WORDS = (
    (re.compile(r"Widen max_lag_s\.?"), "Set filters.max_delay_s in the study file."),
    (re.compile(r"max_lag_s = (\S+) s is fewer than 2 samples(.*); widen it\."),
     r"the lag search ±filters.max_delay_s = ±\1 s is fewer than 2 samples\2; set filters.max_delay_s "
     "to at least a few samples (default 0.05 s)"),
    (re.compile(r"max_lag_s"), "filters.max_delay_s"),
    (re.compile(r"record longer\s+or give a shorter block_s"), "record a longer trial"),
)


def reword(err: ImubioError, name: str, pose_file, imu_file) -> ImubioError:
    """``err`` of the alignment (its own parameter names) as said to a study's user.

    The message names the trial and its files, and the study's keys instead of the
    function's arguments (``filters.max_delay_s``, not ``max_lag_s``).
    """
    text = str(err)
    for pattern, words in _STUDY_WORDS:
        text = pattern.sub(words, text)
    return type(err)(f"trial {name!r} ({_files(pose_file, imu_file)}): {text}")
