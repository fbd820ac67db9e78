"""The whole characterisation from one static-set recording (the paper's first set).

See the package docstring (``imubio.characterisation``) for the rules."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from imubio.characterisation.accelerometer import (
    AccelCalibration,
    _classify_poses,
    _coverage_message,
    _pose_name,
    accel_six_position,
)
from imubio.characterisation.gyroscope import GyroBias, GyroCalibration, gyro_bias, gyro_from_turns
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError, SaturationWarning
from imubio.rests import check_recording, find_rests
from imubio.sensor import ADXL203, ADXRS150, AnalogSensorSpec, saturation_mask
from imubio.units import LOCAL_GRAVITY, STANDARD_GRAVITY

_AXES = "xyz"


@dataclass(frozen=True)
class SensorCalibration:
    """Result of :func:`characterise`.

    Attributes
    ----------
    accel : AccelCalibration
    gyro : GyroCalibration
    gyro_bias : GyroBias
    rests : list of slice
        All rests found.
    pose_labels : list of str
        Per rest: ``"+x"``, ``"-z"``, …, or ``"other"`` (not one axis up/down).
    turns : list of slice
        The turns used for the gyro scale.
    turn_up_S : ndarray, shape (n_turns, 3)
        Measured up direction (unit) in S for each turn.
    """

    accel: AccelCalibration
    gyro: GyroCalibration
    gyro_bias: GyroBias
    rests: list
    pose_labels: list
    turns: list
    turn_up_S: np.ndarray

    def apply(self, acc_V: np.ndarray, gyro_V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Calibrated ``(f_S [m/s²], omega_S [rad/s])``, both (N, 3), from volts (N, 3) each.

        The gyro's g-sensitivity is removed with the calibrated ``f_S``.
        """
        f_S = self.accel.apply(acc_V)
        return f_S, self.gyro.apply(gyro_V, f_S)

    def summary(self, accel_units: str = "V", gyro_units: str = "V") -> pd.DataFrame:
        """One row per axis: zeros, sensitivities (SI and datasheet units), alignment.

        Each key carries the raw unit it is in: the study's ``imu.accel_units`` /
        ``gyro_units`` (``"V"``, ``"counts"``, or an SI unit, for which the zero is in m/s² or
        rad/s and the sensitivity a plain gain). Datasheet units use the standard
        g = 9.80665 m/s²; angles in degrees.

        >>> from imubio.chains.unit import characterise_sensor
        >>> from imubio.study import load_study
        >>> list(characterise_sensor(load_study()).summary("counts", "counts"))[:3]
        ['accel_zero_counts', 'accel_sensitivity_counts_per_mps2', 'accel_sensitivity_counts_per_g']
        """
        acc, gyr = self.accel, self.gyro
        g_rate = np.linalg.solve(gyr.K, gyr.G) * STANDARD_GRAVITY  # (rad/s) per g
        acc_axis = np.degrees(np.arccos(np.clip(np.diag(acc.axes_S), -1, 1)))
        columns = {}
        if accel_units in ("V", "counts"):
            u, per_g, milli = ("V", "mV", 1e3) if accel_units == "V" else ("counts", "counts", 1.0)
            columns |= {f"accel_zero_{u}": acc.zero_V, f"accel_sensitivity_{u}_per_mps2": acc.sensitivity,
                        f"accel_sensitivity_{per_g}_per_g": acc.sensitivity * STANDARD_GRAVITY * milli}
        else:
            columns |= {"accel_zero_mps2": acc.zero_V, "accel_gain": acc.sensitivity}
        columns["accel_axis_to_S_axis_deg"] = acc_axis
        if gyro_units in ("V", "counts"):
            u, per_dps, milli = ("V", "mV", 1e3) if gyro_units == "V" else ("counts", "counts", 1.0)
            columns |= {f"gyro_zero_{u}": gyr.bias_V, f"gyro_sensitivity_{u}_per_radps": gyr.sensitivity,
                        f"gyro_sensitivity_{per_dps}_per_dps": gyr.sensitivity * np.pi / 180 * milli}
        else:
            columns |= {"gyro_zero_radps": gyr.bias_V, "gyro_gain": gyr.sensitivity}
        columns["gyro_misalignment_deg"] = gyr.misalignment_deg()
        columns["gyro_g_sensitivity_dps_per_g"] = np.degrees(np.linalg.norm(g_rate, axis=1))
        return pd.DataFrame(columns, index=pd.Index(list(_AXES), name="axis"))


def characterise(
    acc_V: np.ndarray,
    gyro_V: np.ndarray,
    fs: float,
    turn_angle_deg: float = 360.0,
    g: float = LOCAL_GRAVITY,
    *,
    accel_method: str = "tilt_robust",
    accel_spec: AnalogSensorSpec = ADXL203,
    gyro_spec: AnalogSensorSpec = ADXRS150,
    min_rest_s: float = 1.0,
    refine_turn_axis: bool = True,
) -> SensorCalibration:
    """Characterise the sensor from one static-set recording.

    The recording (sensor alone on a levelled table) holds the six
    orientations (each axis up and down, still for ≥ ``min_rest_s``) and
    three slow turns of ``turn_angle_deg`` about the vertical with each
    sensor axis up in turn, each between two rests. Steps:

    1. :func:`find_rests`;
    2. rests whose gravity is dominantly ±one axis (nominal ``accel_spec``)
       are poses → :func:`accel_six_position`;
    3. :func:`gyro_bias` over all rests with their calibrated ``f_S``;
    4. a turn is the motion between two consecutive rests whose integrated
       gyro (nominal ``gyro_spec`` sensitivity, only to recognise it) is
       within ±25 % of the turn angle and ≥ 90 % about one axis, the axis
       that is up → :func:`gyro_from_turns` with the up direction averaged
       over the two rests, refined to the fitted turn axis.

    Parameters
    ----------
    acc_V, gyro_V : array_like, shape (N, 3)
        Accelerometer and gyro outputs [V], same samples.
    fs : float
        Sampling rate [Hz].
    turn_angle_deg : float, optional
        Angle of each hand turn [deg].
    g : float, optional
        Local gravity [m/s²].
    accel_method : str, optional
        Passed to :func:`accel_six_position`.
    accel_spec, gyro_spec : AnalogSensorSpec, optional
        Nominal models, used only to recognise poses and turns.
    min_rest_s : float, optional
        Shortest rest [s].
    refine_turn_axis : bool, optional
        Fit each turn's axis from the accelerometer (``refine_axis`` of
        :func:`gyro_from_turns`) instead of taking the vertical of the rests.

    Returns
    -------
    SensorCalibration
        ``.accel``, ``.gyro``, ``.gyro_bias``, ``.rests``, ``.pose_labels``,
        ``.turns``, ``.turn_up_S``; ``.summary()`` DataFrame; ``.apply()``.

    Raises
    ------
    DegenerateInputError
        When the recording lacks a pose or a turn (says what was found and
        what is needed), or has NaN samples.

    Warns
    -----
    SaturationWarning
        A turn that reaches the gyro rails is skipped.
    DegenerateGeometryWarning
        The rests lack ±g along some axis (e.g. ``accel_method="paper"`` with
        up poses only): the gyro g-sensitivity is not fitted (G = 0).

    Examples
    --------
    >>> import numpy as np
    >>> from imubio.characterisation import characterise
    >>> rng = np.random.default_rng(3)
    >>> acc = 2.5 + 0.001 * rng.normal(size=(2000, 3))
    >>> gyro = 2.5 + 0.005 * rng.normal(size=(2000, 3))
    >>> try:
    ...     characterise(acc, gyro, 500.0)
    ... except ValueError as e:
    ...     print(str(e)[:60])
    the static set is incomplete: found rests ['other'] but no '
    """
    acc, gyr = check_recording(acc_V, gyro_V, fs)
    rests = find_rests(acc, gyr, fs, min_duration_s=min_rest_s)
    need = (
        f"the static set needs each sensor axis up and down, still for ≥ {min_rest_s:g} s, and "
        f"three {turn_angle_deg:g}° turns about the vertical with x, y and z up in turn"
    )
    if not rests:
        raise DegenerateInputError(f"no rest of ≥ {min_rest_s:g} s found; {need}")
    acc_mean = np.array([acc[s].mean(axis=0) for s in rests])
    gyr_mean = np.array([gyr[s].mean(axis=0) for s in rests])
    axis, sign, clean, _ = _classify_poses(acc_mean, accel_spec, g)
    labels = [_pose_name(a, s) if c else "other" for a, s, c in zip(axis, sign, clean, strict=True)]
    missing = _coverage_message(axis[clean], sign[clean])
    if accel_method == "paper":
        missing = [m for m in missing if "'down'" not in m]
    if missing:
        raise DegenerateInputError(
            f"the static set is incomplete: found rests {labels} but " + ", ".join(missing) + f"; {need}"
        )
    accel = accel_six_position(acc_mean[clean], method=accel_method, g=g, spec=accel_spec)
    f_rest = accel.apply(acc_mean)
    try:
        gb = gyro_bias(gyr_mean, f_rest)
    except DegenerateInputError:
        warnings.warn(
            "the rests do not include each axis up and down, so the gyro g-sensitivity is not "
            "fitted (G = 0; bias = mean of the rests, off by up to ~0.2 °/s)",
            DegenerateGeometryWarning,
            stacklevel=2,
        )
        gb = gyro_bias(gyr_mean, f_rest, fit_g_sensitivity=False)
    f_all = accel.apply(acc)
    sat = saturation_mask(gyr, gyro_spec.rails)
    angle = np.radians(abs(turn_angle_deg))    # the sense is the caller's (gyro_from_turns)
    ext = int(round(0.5 * fs))
    turns, ups = [], []
    for i in range(len(rests) - 1):
        r0, r1 = rests[i], rests[i + 1]
        s = slice(max(r0.start, r0.stop - ext), min(r1.stop, r1.start + ext))
        rate = (gyr[s] - gb.at(f_all[s])) / gyro_spec.nominal_sensitivity
        theta = rate.sum(axis=0) / fs
        mag = np.linalg.norm(theta)
        u0, u1 = f_rest[i] / np.linalg.norm(f_rest[i]), f_rest[i + 1] / np.linalg.norm(f_rest[i + 1])
        k = int(np.argmax(np.abs(theta)))
        if not (0.75 * angle <= mag <= 1.25 * angle and abs(theta[k]) >= 0.9 * mag):
            continue
        if np.dot(u0, u1) < np.cos(np.radians(10.0)) or int(np.argmax(np.abs(u0))) != k:
            continue
        if sat[s].any():
            warnings.warn(
                f"turn {len(turns)} ({s.start / fs:.2f}–{s.stop / fs:.2f} s) reaches the gyro rails "
                f"({int(sat[s].any(axis=1).sum())} samples); skipped — turn more slowly",
                SaturationWarning,
                stacklevel=2,
            )
            continue
        d0 = r0.stop - r0.start
        d1 = r1.stop - r1.start
        u = d0 * u0 + d1 * u1
        turns.append(s)
        ups.append(u / np.linalg.norm(u))
    up_axes = sorted({_AXES[int(np.argmax(np.abs(u)))] for u in ups})
    if len(up_axes) < 3:
        raise DegenerateInputError(
            f"found {len(turns)} usable turn(s) of ~{turn_angle_deg:g}° "
            f"(with {', '.join(up_axes) or 'no axis'} up); the gyro scale and alignment need "
            f"three {turn_angle_deg:g}° turns about the vertical between rests, with x, y and z up "
            "in turn, slow enough to stay within the gyro range"
        )
    ups = np.array(ups)
    gyro = gyro_from_turns(gyr, fs, turns, ups, gb, np.radians(turn_angle_deg), f_all, g=g,
                           accel=accel, refine_axis=refine_turn_axis)
    return SensorCalibration(accel, gyro, gb, rests, labels, turns, ups)


#: imucal's names of the six positions: (axis, sign) of the specific force (the up axis).
SECTION_POSES = {"x_p": (0, 1), "x_a": (0, -1), "y_p": (1, 1), "y_a": (1, -1), "z_p": (2, 1), "z_a": (2, -1)}
#: imucal's names of the three turns, each about the axis that is up in its ``_p`` position.
SECTION_TURNS = ("x_rot", "y_rot", "z_rot")


def characterise_sections(
    acc_V: np.ndarray,
    gyro_V: np.ndarray,
    fs: float,
    sections: dict,
    turn_angle_deg: float = 360.0,
    g: float = LOCAL_GRAVITY,
    *,
    accel_method: str = "tilt_robust",
    accel_spec: AnalogSensorSpec = ADXL203,
    gyro_spec: AnalogSensorSpec = ADXRS150,
    refine_turn_axis: bool = True,
) -> SensorCalibration:
    """Characterise the sensor from a session the operator has cut into sections (imucal's).

    The same models as :func:`characterise`, on the sections given instead of the rests
    and turns found: the six positions ``x_p, x_a, y_p, y_a, z_p, z_a`` (axis up, axis
    down) are the rests → :func:`accel_six_position` and :func:`gyro_bias`; each turn
    ``x_rot, y_rot, z_rot`` is integrated over its section exactly, as imucal does, about
    the axis that is up (its ``_p`` position's vertical, refined to the fitted turn axis)
    → :func:`gyro_from_turns`. Other sections are ignored. The nominal models only check
    that each position reads the axis its label says.

    Parameters
    ----------
    acc_V, gyro_V : array_like, shape (N, 3)
        Raw outputs (volts, counts, or SI), same samples.
    fs : float
        Sampling rate [Hz].
    sections : dict of str to slice
        Sample range of each section (``section_files.read_section_list`` or
        ``section_files.sections_from_labels``).
    turn_angle_deg, g, accel_method, accel_spec, gyro_spec, refine_turn_axis
        As :func:`characterise`.

    Returns
    -------
    SensorCalibration
        ``rests`` are the six positions, ``pose_labels`` their ``"+x"`` … ``"-z"``,
        ``turns`` the three turn sections.

    Raises
    ------
    DegenerateInputError
        A section missing or outside the recording, a position whose gravity is not on
        the axis its label says, or a turn that reaches the gyro rails.

    Examples
    --------
    >>> import numpy as np
    >>> from imubio.characterisation import characterise_sections
    >>> try:
    ...     characterise_sections(np.zeros((10, 3)), np.zeros((10, 3)), 100.0, {"x_p": slice(0, 5)})
    ... except ValueError as e:
    ...     print(str(e)[:62])
    the session's sections lack x_a, y_p, y_a, z_p, z_a, x_rot, y_
    """
    need = list(SECTION_POSES) + list(SECTION_TURNS)
    missing = [s for s in need if s not in sections]
    if missing:
        raise DegenerateInputError(
            f"the session's sections lack {', '.join(missing)}; a Ferraris session has "
            f"{', '.join(need)} (each axis up and down, and a turn about each axis)")
    acc, gyr = check_recording(acc_V, gyro_V, fs)
    n = acc.shape[0]
    for name in need:
        s = sections[name]
        if not (0 <= s.start < s.stop <= n):
            raise DegenerateInputError(f"section {name!r} (samples {s.start}–{s.stop}) is not within "
                                       f"the recording's {n} samples")
    rests = [sections[k] for k in SECTION_POSES]
    acc_mean = np.array([acc[s].mean(axis=0) for s in rests])
    gyr_mean = np.array([gyr[s].mean(axis=0) for s in rests])
    axis, sign, clean, u = _classify_poses(acc_mean, accel_spec, g)
    for (name, (j, sg)), a, s, c, ui in zip(SECTION_POSES.items(), axis, sign, clean, u, strict=True):
        if not c or a != j or s != sg:
            raise DegenerateInputError(
                f"section {name!r} reads {np.round(ui, 2).tolist()} g (nominal {accel_spec.name}), "
                f"not {'+' if sg > 0 else '-'}{_AXES[j]} up: check the section labels, the channel "
                "order and the units")
    accel = accel_six_position(acc_mean, method=accel_method, g=g, spec=accel_spec)
    f_rest = accel.apply(acc_mean)
    gb = gyro_bias(gyr_mean, f_rest)
    f_all = accel.apply(acc)
    turns = [sections[k] for k in SECTION_TURNS]
    sat = saturation_mask(gyr, gyro_spec.rails)
    for name, s in zip(SECTION_TURNS, turns, strict=True):
        if sat[s].any():
            raise DegenerateInputError(f"turn section {name!r} reaches the gyro rails "
                                       f"({int(sat[s].any(axis=1).sum())} samples); turn more slowly")
    ups = np.array([f_rest[2 * k] / np.linalg.norm(f_rest[2 * k]) for k in range(3)])
    gyro = gyro_from_turns(gyr, fs, turns, ups, gb, np.radians(turn_angle_deg), f_all, g=g,
                           accel=accel, refine_axis=refine_turn_axis)
    labels = [_pose_name(j, sg) for j, sg in SECTION_POSES.values()]
    return SensorCalibration(accel, gyro, gb, rests, labels, turns, ups)
