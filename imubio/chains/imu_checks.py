"""Checks of a study's IMU against what its recordings can tell (the chain calls them;
:mod:`imubio.chains.checks` holds the others).

The IMU's units against its values (:func:`imu_units`), accelerometer and gyro axes that belong
together and turns of the stated sense (:func:`turn_axes`, :func:`turn_units`), channels that never
move (:func:`dead_channels`) and a noise recording long and still enough (:func:`noise_record`).
Importable from :mod:`imubio.chains.checks` too.
"""

from __future__ import annotations

import warnings

import numpy as np

from imubio import sensor
from imubio.errors import DataQualityWarning, StudyError, number_text
from imubio.rests import find_rests
from imubio.study import ImuSpec
from imubio.study.recordings import sensor_specs
from imubio.units import ACCEL_UNITS, LOCAL_GRAVITY, STANDARD_GRAVITY


# ----------------------------------------------------------------------------- the IMU
def _g_of(accel_raw: np.ndarray, zero: float, sens: float) -> float:
    """Median magnitude of the specific force [m/s²] if the values are in the given units."""
    return float(np.median(np.linalg.norm((accel_raw - zero) / sens, axis=1)))


def imu_units(imu: ImuSpec, accel: np.ndarray, gyro: np.ndarray, what: str, g: float = LOCAL_GRAVITY) -> None:
    """Check that a static recording's accelerometer reads about 1 g in the units ``imu`` (the
    study's ``[imu]``) gives.

    A static set is mostly still, so the median magnitude of the specific force is
    gravity. Values that read as 1 g only under another ``imu.accel_units`` (volts,
    m/s², g), or only on the gyro's channels, say which setting is wrong.

    Parameters
    ----------
    accel, gyro : ndarray, shape (N, 3) — as ``recordings.load_imu`` returns them (volts,
        or SI for channels the study gives in other units)

    Raises
    ------
    StudyError
        The accelerometer does not read about ``g``; names the setting to check.
    """
    accel_spec, _ = sensor_specs(imu)
    unit = imu.accel_units
    seen = _g_of(accel, accel_spec.nominal_zero, accel_spec.nominal_sensitivity)
    if 0.7 * g <= seen <= 1.3 * g:
        return
    volts = sensor.spec_by_name(imu.accel_model)
    raw = accel / (ACCEL_UNITS[unit] or 1.0)  # the numbers as the file holds them
    reads = {"V": _g_of(raw, volts.nominal_zero, volts.nominal_sensitivity),
             "m/s^2": _g_of(raw, 0.0, 1.0), "g": _g_of(raw, 0.0, 1.0 / STANDARD_GRAVITY)}
    per_axis = ", ".join(number_text(v) for v in np.median(raw, axis=0))
    head = (f"{what}: at rest the accelerometer channels {list(imu.accel_channels)} read "
            f"|f| ≈ {number_text(seen)} m/s² as imu.accel_units = {unit!r} (median values {per_axis})"
            f"; gravity is {number_text(g)} m/s²")
    fits = [u for u, v in reads.items() if u != unit and 0.7 * g <= v <= 1.3 * g]
    if fits:
        u = fits[0]
        looks = {"V": "volts", "m/s^2": "m/s²", "g": "g"}[u]
        both = {"V": " (imu.units = 'V' sets both sensors)",
                "m/s^2": " (imu.units = 'SI' sets m/s² and rad/s)"}.get(u, "")
        raise StudyError(f"{head}. The values look like {looks}: set imu.accel_units = {u!r}{both} "
                         "in the study file")
    for zero, sens in ((accel_spec.nominal_zero, accel_spec.nominal_sensitivity),
                       (volts.nominal_zero, volts.nominal_sensitivity), (0.0, 1.0)):
        if 0.7 * g <= _g_of(gyro, zero, sens) <= 1.3 * g:
            raise StudyError(f"{head}, and the gyro channels {list(imu.gyro_channels)} do "
                             "read it: imu.accel_channels and imu.gyro_channels look swapped")
    raise StudyError(f"{head}. Check imu.accel_units, imu.accel_model "
                     f"({imu.accel_model!r}) and imu.accel_channels")


def _turns(imu: ImuSpec, accel_raw: np.ndarray, gyro_raw: np.ndarray, fs: float):
    """Each stretch between two rests with one accelerometer axis up at both: (slice, up axis,
    the gyro integrated over it [rad, as the study's units make it], shape (3,))."""
    accel_spec, gyro_spec = sensor_specs(imu)
    try:
        rests = find_rests(accel_raw, gyro_raw, fs)
    except ValueError:
        return
    f = [(accel_raw[r] - accel_spec.nominal_zero).mean(0) for r in rests]
    bias = np.mean([gyro_raw[r].mean(0) for r in rests], axis=0) if rests else 0.0
    for i in range(len(rests) - 1):
        u0, u1 = f[i] / np.linalg.norm(f[i]), f[i + 1] / np.linalg.norm(f[i + 1])
        if u0 @ u1 < np.cos(np.radians(10.0)):
            continue
        s = slice(rests[i].stop, rests[i + 1].start)
        theta = ((gyro_raw[s] - bias) / gyro_spec.nominal_sensitivity).sum(0) / fs
        yield s, int(np.argmax(np.abs(u0))), theta


def turn_axes(imu: ImuSpec, turn_angle_deg: float, accel_raw: np.ndarray, gyro_raw: np.ndarray,
              fs: float) -> str | None:
    """A note when the static set's turns show on another gyro axis than the one up.

    A turn about the vertical between two rests with accelerometer axis k up must show
    on gyro axis k; on another axis, the channel lists give the sensor's axes in
    different orders. Returns the note (for an error message), or None.
    """
    angle = np.radians(abs(turn_angle_deg))
    axes = "xyz"
    for s, up, theta in _turns(imu, accel_raw, gyro_raw, fs):
        k = int(np.argmax(np.abs(theta)))
        if 0.75 * angle <= np.linalg.norm(theta) <= 1.25 * angle and k != up:
            return (f"the turn at {number_text(s.start / fs, 4)}–{number_text(s.stop / fs, 4)} s, with "
                    f"accelerometer axis {axes[up]} ({imu.accel_channels[up]!r}) up, shows "
                    f"on gyro channel {imu.gyro_channels[k]!r} (the study's {axes[k]}): "
                    "imu.accel_channels and imu.gyro_channels must list the sensor's x, y, z "
                    "in the same order")
    return None


def turn_units(imu: ImuSpec, turn_angle_deg: float, accel_raw: np.ndarray, gyro_raw: np.ndarray,
               fs: float) -> str | None:
    """A note when the static set's turns integrate to 57.3 times (or 1/57.3 of) the turn angle.

    A gyro logged in °/s read as rad/s (``imu.gyro_units = "rad/s"``, or ``imu.units = "SI"``)
    integrates a 360° turn to 360 rad; one in rad/s read as °/s to 6.3°. Returns the note
    naming the key to set, or None (no turn fits either way, or one fits as given).

    Parameters
    ----------
    imu : ImuSpec — the study's ``[imu]``; turn_angle_deg : float — ``characterisation.turn_angle_deg``
    accel_raw, gyro_raw : ndarray, shape (N, 3) — the static set as ``recordings.load_imu`` gives it
    fs : float — its rate [Hz]
    """
    angle, deg = np.radians(abs(turn_angle_deg)), float(np.degrees(1.0))
    seen = [(s, float(np.linalg.norm(theta)) / angle) for s, _, theta in _turns(imu, accel_raw, gyro_raw, fs)]
    if not seen or any(0.75 <= r <= 1.25 for _, r in seen):
        return None
    for factor, given, looks in ((deg, "rad/s", "deg/s"), (1 / deg, "deg/s", "rad/s")):
        fits = [(s, r) for s, r in seen if 0.75 <= r / factor <= 1.25]
        if fits and imu.gyro_units == given:
            s, r = fits[0]
            return (f"the turn at {number_text(s.start / fs, 4)}–{number_text(s.stop / fs, 4)} s integrates to "
                    f"{r * abs(turn_angle_deg):.0f}° as imu.gyro_units = {given!r}, {number_text(r)} times "
                    f"characterisation.turn_angle_deg = {turn_angle_deg:g}°: the gyro's values look like "
                    f"{looks}, read as {given}; set imu.gyro_units = \"{looks}\" in the study file"
                    + (" (imu.units = \"SI\" means m/s² and rad/s)" if given == "rad/s" else ""))
    return None


def dead_channels(imu: ImuSpec, name: str, accel_raw: np.ndarray, gyro_raw: np.ndarray) -> None:
    """Warn of an IMU channel that is constant through a trial (dead or unplugged).

    Warns
    -----
    DataQualityWarning
        Names the trial and channel.
    """
    labels = list(imu.accel_channels) + list(imu.gyro_channels)
    values = np.hstack([accel_raw, gyro_raw])
    dead = [lab for lab, span in zip(labels, np.ptp(values, axis=0), strict=True) if span == 0]
    if dead:
        warnings.warn(f"trial {name!r}: IMU channel(s) {dead} do not change at all during the "
                      "trial (a dead or unplugged channel); its ω and force are wrong. Check the "
                      "sensor and its cable, or leave the trial out of sit_to_stand.files",
                      DataQualityWarning, stacklevel=3)


# --------------------------------------------------------------------------- anatomy
#: A noise record's length [s]: refused below the first, warned below the second (the Allan
#: deviation's bias instability sits at τ of tens to hundreds of seconds; docs/noise.md).
NOISE_RECORD_S = (60.0, 600.0)
#: |ω| above this in any 1-s mean of a noise record [°/s]: the sensor was moved.
NOISE_STILL_DPS = 3.0


def noise_record(name: str, omega_S: np.ndarray, fs: float) -> None:
    """Refuse a ``[noise]`` record too short or not still for an Allan deviation; warn when short.

    Parameters
    ----------
    omega_S : ndarray, shape (N, 3) — the calibrated gyro [rad/s]; fs — its rate [Hz]

    Raises
    ------
    StudyError
        Under the first of :data:`NOISE_RECORD_S` (seconds), or a 1-s mean of |ω| above :data:`NOISE_STILL_DPS`.

    Warns
    -----
    DataQualityWarning
        Under the second: the long-τ figures (bias instability, rate
        random walk) are not resolved.
    """
    seconds = len(omega_S) / fs
    short, enough = NOISE_RECORD_S
    what = ("a still recording of the sensor alone, at least 10 minutes (better an hour or two), as "
            "[noise] files")
    if seconds < short:
        raise StudyError(f"[noise] {name!r} is {number_text(seconds, 3)} s long; the Allan deviation needs {what}")
    block = max(int(fs), 1)
    n = len(omega_S) // block
    means = np.degrees(np.linalg.norm(omega_S[:n * block].reshape(n, block, 3).mean(axis=1), axis=1))
    if np.nanmax(means) > NOISE_STILL_DPS:
        k = int(np.nanargmax(means))
        raise StudyError(f"[noise] {name!r} is not still: the gyro turns at {number_text(means[k], 3)} °/s around "
                         f"{number_text(k * block / fs, 4)} s (a still sensor reads its noise, well under "
                         f"{NOISE_STILL_DPS:g} °/s in any second); the Allan deviation needs {what}")
    if seconds < enough:
        warnings.warn(f"[noise] {name!r} is {number_text(seconds / 60, 3)} min long: its white noise is measured, but "
                      "the bias instability and rate random walk sit at averaging times it cannot resolve "
                      "(they need 10 minutes at least, better an hour or two)", DataQualityWarning, stacklevel=3)
