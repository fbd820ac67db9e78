"""An IMU on its own clock brought onto the optical one, trial by trial.

A vendor's IMU keeps its own time (microseconds since power-on, milliseconds since the
epoch, a counter starting anywhere), so its samples and the markers' frames share no
zero. ``[imu] clock = "own"`` (the default for a vendor's file) finds, per trial, the
offset ``IMU clock − optical clock`` from the one quantity both systems see whatever the
sensor's mounting: the segment's rate of turn |ω|, from the gyro and from the markers.

1. **Coarse**: both |ω| on a grid of :data:`GRID_HZ` (low-passed at :data:`CUTOFF_HZ`),
   cross-correlated over every offset at once (FFT, ``scipy.signal.correlate``).
2. **Fine**: the markers' |ω| put on the IMU's own samples at the coarse offset, the lag
   refined to a fraction of an IMU sample within ±2 grid steps
   (:func:`imubio.signals.estimate_lag`).

The offset then holds the gyro's filter lag too, so the study's delay search
(``filters.max_delay_s``) finds what is left, near zero. ``imu.time_offset_s`` gives the
offset instead, and a pulse both systems recorded (``imu.sync_column`` in the IMU file,
``imu.optical_sync`` in the C3D's analogs) gives it as the difference of their rising edges.
A still recording (a static pose) has no turn to correlate: its first IMU sample is put at its
first marker frame, which is all a still pose needs. Files of two recordings are refused: their
|ω| match at no offset, or match in shape (two rises look alike) but not in speed.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from imubio import kinematics, markers, rotations, signals
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError
from imubio.files.c3d import read_c3d
from imubio.sensor import flat_top_mask
from imubio.study.recordings import load_imu, load_markers, load_pose, parsed, sensor_specs

__all__ = ["ClockOffset", "find_offset", "offset_for", "rising_edge", "trial_imu", "GRID_HZ", "CUTOFF_HZ",
           "STILL_DPS", "MIN_R", "SPEED_RATIO"]

#: The coarse search's grid [Hz]: fine enough that the fine search (±2 steps) starts within
#: 10 ms; coarse enough that an hour's IMU file is a few hundred thousand samples.
GRID_HZ = 100.0
#: Low-pass of both |ω| before the coarse search [Hz]: the movement, not the markers' noise.
CUTOFF_HZ = 6.0
#: Below this peak |ω| [°/s] a recording is still: no offset can be measured from it.
STILL_DPS = 20.0
#: The correlation of the two |ω| at the offset found must reach this: one recording's reach
#: 0.98–1.00 on the twin and BROAD; unrelated movements stay far below (two rises, though, reach
#: 0.86: :data:`SPEED_RATIO` tells them apart).
MIN_R = 0.6
#: The gyro's peak |ω| over the markers' must lie within this (calibrated gyros agree within a
#: few %; the nominal scale of an uncalibrated one within 10 %; another trial's files differ 2×).
SPEED_RATIO = (0.75, 1.33)
#: Around a clipped stretch of the gyro, this much [s] sits out of the offset too.
CLIP_GUARD_S = 0.02


@dataclass(frozen=True)
class ClockOffset:
    """IMU clock minus optical clock for one recording [s], and how it was found."""

    offset_s: float
    how: str
    r: float | None = None


def _grid(time: np.ndarray, speed: np.ndarray, fs: float):
    """``speed`` on a uniform grid of :data:`GRID_HZ` from ``time[0]``, low-passed; NaN → mean."""

    n = int(np.floor((time[-1] - time[0]) * GRID_HZ)) + 1
    tg = time[0] + np.arange(n) / GRID_HZ
    x = np.asarray(speed, float).copy()
    ok = np.isfinite(x)
    if ok.sum() < 2:
        return tg, np.zeros(n)
    x[~ok] = np.interp(time[~ok], time[ok], x[ok])
    if fs > 2.5 * CUTOFF_HZ and len(x) > 30:
        x = signals.lowpass(x, fs, CUTOFF_HZ)
    xg = np.interp(tg, time, x)
    return tg, xg - xg.mean()


def _smooth(speed: np.ndarray, fs: float) -> np.ndarray:
    """|ω| low-passed at :data:`CUTOFF_HZ`, zero-phase, stretch by stretch between gaps."""

    x = np.asarray(speed, float)
    if fs <= 2.5 * CUTOFF_HZ:
        return x
    return signals.lowpass_runs(x[:, None], fs, CUTOFF_HZ)[:, 0]


def find_offset(t_imu: np.ndarray, speed_imu: np.ndarray, fs_imu: float,
                t_optical: np.ndarray, speed_optical: np.ndarray, fs_optical: float,
                where: str = "the trial") -> ClockOffset:
    """The IMU clock minus the optical clock [s] from the two |ω| [rad/s] of one recording.

    Raises
    ------
    DegenerateInputError
        The two |ω| match at no offset (r below :data:`MIN_R`): the files are not of one
        recording, or the IMU is not on the markers' segment.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 20, 0.01)
    >>> w = np.exp(-((t - 8) / 0.6) ** 2) + 0.6 * np.exp(-((t - 13) / 0.4) ** 2)
    >>> t_imu = np.arange(0, 30, 0.002)
    >>> w_imu = np.interp(t_imu - 1234.5678 + 1230.0, t, w)   # IMU clock = optical + 4.5678 s
    >>> found = find_offset(t_imu + 1230.0, w_imu, 500.0, t, w, 100.0)
    >>> print(f"{found.offset_s:.4f} s")
    1234.5678 s
    """
    from scipy.signal import correlate, correlation_lags  # scipy.signal only for a clock found by correlation

    ti, si = _grid(t_imu, speed_imu, fs_imu)
    to, so = _grid(t_optical, speed_optical, fs_optical)
    c = correlate(si, so, mode="full", method="fft")
    lags = correlation_lags(len(si), len(so), mode="full")
    k = int(lags[int(np.argmax(c))])
    coarse = ti[0] - to[0] + k / GRID_HZ
    # the fine lag: both low-passed alike (zero-phase: no lag of their own; the markers' |ω| is
    # noisy), the markers' put on the IMU's own samples at the coarse offset
    x = signals.resample(t_optical, _smooth(speed_optical, fs_optical), t_imu - coarse)
    y = _smooth(speed_imu, fs_imu)
    ok = np.isfinite(x) & np.isfinite(y)
    r = float(np.corrcoef(x[ok], y[ok])[0, 1]) if ok.sum() > 10 else 0.0
    if not r >= MIN_R:
        raise DegenerateInputError(
            f"{where}: the IMU's rate of turn and the markers' match at no clock offset (best r = {r:.2f} "
            f"at {coarse:+.3f} s, at least {MIN_R} expected): the IMU file and the marker file are not of "
            "one recording, or the IMU is not on the markers' segment. Pair the trial's files, or give "
            "the offset as imu.time_offset_s")
    # two recordings of one movement correlate as well as one recording does: their speeds do not
    peaks = np.percentile(y[ok], 99), np.percentile(x[ok], 99)
    if not SPEED_RATIO[0] <= peaks[0] / peaks[1] <= SPEED_RATIO[1]:
        raise DegenerateInputError(
            f"{where}: at the best clock offset ({coarse:+.3f} s, r = {r:.2f}) the gyro turns at up to "
            f"{np.degrees(peaks[0]):.0f} °/s but the markers' segment at {np.degrees(peaks[1]):.0f} °/s: the IMU "
            "file and the marker file are of two recordings (two trials' files swapped?), or the IMU is not on the "
            "markers' segment. Pair the trial's files, or give the offset as imu.time_offset_s")
    window = max(2.0 / GRID_HZ, 3.0 / fs_imu)  # two grid steps, and at least three IMU samples
    try:
        fine = signals.estimate_lag(x, y, fs_imu, max_lag_s=window)
    except DegenerateInputError:
        warnings.warn(f"{where}: the clock offset's fine search found no peak within ±{window * 1e3:g} ms of "
                      f"the coarse one ({coarse:+.4f} s); the coarse offset is used (a {1e3 / GRID_HZ:g} ms "
                      "grid): check the trial's ω trace", DegenerateGeometryWarning, stacklevel=2)
        return ClockOffset(coarse, f"own clock, offset {coarse:+.4f} s (coarse only)", r)
    offset = coarse + fine
    return ClockOffset(offset, f"own clock, offset {offset:+.6f} s found from |ω| (r = {r:.3f})", r)


def rising_edge(time: np.ndarray, pulse: np.ndarray, where: str) -> float:
    """Time [s] of a sync pulse's first rising edge: where it first crosses halfway between its
    low and high levels (1st and 99th percentiles), interpolated between the two samples.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(100) / 100.0
    >>> print(f"{rising_edge(t, (t >= 0.423).astype(float), 'x'):.3f}")
    0.425
    """
    x = np.asarray(pulse, float)
    ok = np.isfinite(x)
    if ok.sum() < 2:
        raise DegenerateInputError(f"{where}: the sync channel is empty")
    low, high = np.percentile(x[ok], [1, 99])
    if not high > low:
        raise DegenerateInputError(f"{where}: the sync channel never changes (it stays at {low:g}): no pulse "
                                   "to align the clocks on; check the channel, or leave imu.sync_column out")
    mid = 0.5 * (low + high)
    up = np.flatnonzero((x[:-1] < mid) & (x[1:] >= mid))
    if up.size == 0:
        raise DegenerateInputError(f"{where}: the sync channel has no rising edge (it starts high); "
                                   "record the pulse after both systems started")
    k = int(up[0])
    return float(time[k] + (mid - x[k]) / (x[k + 1] - x[k]) * (time[k + 1] - time[k]))


def _sync_offset(study, rec, sig) -> ClockOffset:
    """The offset from a pulse both systems recorded (``imu.sync_column``, ``imu.optical_sync``)."""

    if rec.c3d is None:
        raise DegenerateInputError(f"trial {rec.name!r}: imu.optical_sync names a C3D analog channel, but the "
                                   "trial's markers are not in a C3D file")
    trial = parsed(read_c3d, rec.c3d)
    pulse = trial.analogs_of([study.imu.optical_sync])[:, 0]
    t_opt = rising_edge(trial.analog_time, pulse, f"trial {rec.name!r}, {rec.c3d.name} {study.imu.optical_sync!r}")
    t_imu = rising_edge(sig.time, sig.sync, f"trial {rec.name!r}, IMU column {study.imu.sync_column!r}")
    offset = t_imu - t_opt
    return ClockOffset(offset, f"own clock, offset {offset:+.6f} s from the sync pulse's rising edge")


def _gyro_speed(sig, imu, sensor_cal=None) -> np.ndarray:
    """|ω| [rad/s] from the gyro: through the sensor's calibration when there is one (its bias
    and axes move the lag by a millisecond), else SI as is or volts and counts by the nominal
    scale with each axis' median removed (the still parts of a trial carry the bias). NaN where
    an axis is clipped flat (and :data:`CLIP_GUARD_S` around it): a clipped |ω| pulls the lag."""

    g = np.asarray(sig.gyro_raw, float)
    if sensor_cal is not None:
        speed = np.linalg.norm(sensor_cal.apply(sig.accel_raw, g)[1], axis=1)
    else:
        if imu.gyro_units in ("V", "counts"):
            spec = sensor_specs(imu)[1]
            g = (g - spec.nominal_zero) / spec.nominal_sensitivity
        speed = np.linalg.norm(g - np.nanmedian(g, axis=0), axis=1)
    guard = int(round(CLIP_GUARD_S * sig.fs))
    for start, stop in zip(*signals.true_runs(flat_top_mask(g).any(axis=1)), strict=True):
        speed[max(start - guard, 0):stop + guard] = np.nan
    return speed


_CACHE: dict = {}


def offset_for(study, rec, sig, sensor_cal=None) -> ClockOffset:
    """The clock offset of recording ``rec`` (its IMU ``sig`` from ``recordings.load_imu``)."""
    imu = study.imu
    if imu.time_offset_s is not None:
        return ClockOffset(imu.time_offset_s, f"own clock, offset {imu.time_offset_s:+.6f} s "
                                              "(imu.time_offset_s)")
    if imu.sync_column is not None:
        return _sync_offset(study, rec, sig)
    key = (repr(rec), repr(study.segment), repr(imu), _stamp(rec), repr(sensor_cal))
    if key not in _CACHE:
        _CACHE[key] = _measure(study, rec, sig, sensor_cal)
    return _CACHE[key]


def _stamp(rec) -> tuple:
    paths = [p for p in (rec.c3d, rec.csv, rec.hdf5, rec.pose, rec.trc, rec.markers_csv, rec.imu) if p]
    return tuple((str(p), p.stat().st_mtime_ns, p.stat().st_size) for p in paths)


def _optical_speed(study, rec):
    """(time, fs, |ω| [rad/s]) of the markers' segment: a rigid fit of its cluster, or of its
    landmarks when it has no cluster of three (any frame fixed to the segment turns alike); a
    rigid body's pose table as it is."""

    if study.segment.kind == "rigid_body":
        time, fs, q = load_pose(study, rec)
    else:
        cluster = list(study.segment.cluster)
        labels = cluster if len(cluster) >= 3 else list(study.segment.anatomical)
        trial = load_markers(rec)
        time, fs = trial.point_time, float(trial.point_rate)
        pts = markers.fill_gaps(trial.markers(labels), fs, study.max_gap_s)
        with warnings.catch_warnings():  # frames with < 3 markers are NaN, which is all we need
            warnings.simplefilter("ignore")
            fit = markers.fit_cluster(pts, markers.cluster_reference(pts))
        q = rotations.quat_from_matrix(np.where(np.isfinite(fit.R_G_M), fit.R_G_M, np.eye(3)))
        q[~np.isfinite(fit.R_G_M).all(axis=(1, 2))] = np.nan
    if fs > 2.5 * CUTOFF_HZ:  # the pose low-passed before it is differentiated, as the chains do
        q = signals.lowpass_runs(rotations.quat_unwrap(q), fs, CUTOFF_HZ)
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return time, fs, np.linalg.norm(kinematics.angular_velocity(q, fs), axis=1)


def _measure(study, rec, sig, sensor_cal) -> ClockOffset:
    t_opt, fs_opt, w_opt = _optical_speed(study, rec)
    w_imu = _gyro_speed(sig, study.imu, sensor_cal)
    _, smooth = _grid(sig.time, w_imu, sig.fs)  # the gyro's |ω|: far less noisy than the markers'
    if np.degrees(np.percentile(smooth, 99) - np.percentile(smooth, 1)) < STILL_DPS:
        offset = float(sig.time[0] - t_opt[0])
        return ClockOffset(offset, f"own clock, still recording: its first IMU sample put at its first "
                                   f"marker frame (offset {offset:+.4f} s)")
    return find_offset(sig.time, w_imu, sig.fs, t_opt, w_opt, fs_opt, where=f"trial {rec.name!r}")


def trial_imu(study, rec, sensor_cal=None):
    """The IMU of a recording with markers, on the optical clock (``recordings.load_imu``'s
    ``ImuSignals`` with ``time`` shifted and ``clock`` saying how). ``sensor_cal``: the
    sensor's calibration (``characterisation.SensorCalibration``), if the chain has it."""

    sig = load_imu(study.imu, rec)
    if study.imu.clock == "optical":
        return sig
    found = offset_for(study, rec, sig, sensor_cal)
    return replace(sig, time=sig.time - found.offset_s, clock=found.how, clock_offset_s=found.offset_s)
