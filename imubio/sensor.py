"""Analog sensor models: the ADXL203 accelerometer and the ADXRS150 gyroscope.

The sensor of Kamnik et al. is built from two dual-axis ADXL203 accelerometers
and three single-axis ADXRS150 rate gyroscopes (paper, Section 2). Their
outputs are voltages; this module holds the datasheet model of each part and
the conversion volts ⇄ physical units.

Every quantity is stored in SI: specific force in m/s², angular rate in
rad/s, sensitivities in V/(m/s²) and V/(rad/s), noise densities in
(m/s²)/√Hz and (rad/s)/√Hz. Datasheet values quoted in "g" are converted with
the *standard* gravity :data:`imubio.units.STANDARD_GRAVITY` = 9.80665 m/s² (the unit "g"
of the datasheets, a definition, not the local gravity of a lab; the math in
:mod:`imubio.calibration` takes the local ``g`` as a keyword instead).

Arrays are time-first: ``volts`` has shape (N, K), one column per channel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imubio.errors import DegenerateInputError, StudyError
from imubio.signals import true_runs
from imubio.units import STANDARD_GRAVITY

__all__ = [
    "AnalogSensorSpec",
    "ADXL203",
    "ADXRS150",
    "SENSOR_SPECS",
    "spec_by_name",
    "saturation_mask",
    "saturated_samples",
    "filter_lag_s",
]

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class AnalogSensorSpec:
    """Datasheet model of one analog inertial sensor channel, in SI.

    Parameters
    ----------
    name : str
        Part name, e.g. ``"ADXL203"``.
    full_scale : float
        Specified measurement range, ± this value [m/s² or rad/s].
    nominal_sensitivity : float
        Typical output change per unit input [V/(m/s²) or V/(rad/s)].
    nominal_zero : float
        Typical output at zero input [V].
    rails : tuple of float
        ``(low_V, high_V)``: where the output stops following the input
        (output swing limit or clamp) [V].
    bandwidth_hz : float
        −3 dB frequency of the single-pole output filter [Hz].
    noise_density : float
        Output noise spectral density referred to the input
        [(m/s²)/√Hz or (rad/s)/√Hz].
    quantity : str
        ``"specific force"`` or ``"angular rate"``.
    unit : str
        SI unit of the input quantity, ``"m/s^2"`` or ``"rad/s"``.

    Examples
    --------
    >>> from imubio.sensor import ADXRS150
    >>> round(ADXRS150.nominal_sensitivity, 4)     # V/(rad/s)
    0.7162
    """

    name: str
    full_scale: float
    nominal_sensitivity: float
    nominal_zero: float
    rails: tuple[float, float]
    bandwidth_hz: float
    noise_density: float
    quantity: str = ""
    unit: str = ""


#: ADXL203 dual-axis accelerometer (Analog Devices datasheet, Vs = 5 V):
#: ±1.7 g, 1000 mV/g, zero 2.5 V, 110 µg/√Hz, single pole set to 50 Hz here.
#: Rails (0.2 V, 4.8 V): the output amplifier's swing limit at Vs = 5 V,
#: taken conservatively 0.2 V inside the supply (the datasheet's swing is
#: within ~0.05–0.2 V of the supply depending on load); beyond ±1.7 g the
#: output still follows the input up to these limits (≈ ±2.3 g).
ADXL203 = AnalogSensorSpec(
    name="ADXL203",
    full_scale=1.7 * STANDARD_GRAVITY,
    nominal_sensitivity=1.0 / STANDARD_GRAVITY,
    nominal_zero=2.5,
    rails=(0.2, 4.8),
    bandwidth_hz=50.0,
    noise_density=110e-6 * STANDARD_GRAVITY,
    quantity="specific force",
    unit="m/s^2",
)

#: ADXRS150 single-axis rate gyroscope (Analog Devices datasheet, Vs = 5 V):
#: ±150 °/s, 12.5 mV/(°/s), zero 2.5 V, 0.05 (°/s)/√Hz, single pole 40 Hz.
#: Rails 2.5 ∓ 2.25 V = (0.25 V, 4.75 V): the output clamps near ±180 °/s.
ADXRS150 = AnalogSensorSpec(
    name="ADXRS150",
    full_scale=150.0 * _DEG,
    nominal_sensitivity=12.5e-3 / _DEG,
    nominal_zero=2.5,
    rails=(2.5 - 2.25, 2.5 + 2.25),
    bandwidth_hz=40.0,
    noise_density=0.05 * _DEG,
    quantity="angular rate",
    unit="rad/s",
)

#: Every known spec by upper-case name.
SENSOR_SPECS: dict[str, AnalogSensorSpec] = {s.name.upper(): s for s in (ADXL203, ADXRS150)}


def spec_by_name(name: str) -> AnalogSensorSpec:
    """Look up a sensor model by part name (case-insensitive).

    Parameters
    ----------
    name : str
        Part name as written in a study file, e.g. ``"ADXL203"``.

    Returns
    -------
    AnalogSensorSpec

    Raises
    ------
    StudyError
        If the name is unknown; the message lists the known names.

    Examples
    --------
    >>> from imubio.sensor import spec_by_name
    >>> spec_by_name("adxrs150").bandwidth_hz
    40.0
    """
    key = str(name).strip().upper()
    if key not in SENSOR_SPECS:
        raise StudyError(
            f"unknown sensor model {name!r}; known models are "
            f"{', '.join(sorted(SENSOR_SPECS))}. Check accel_model/gyro_model in the study file."
        )
    return SENSOR_SPECS[key]


def saturation_mask(
    volts: np.ndarray,
    rails: tuple[float, float] | np.ndarray,
    margin_V: float = 0.05,
) -> np.ndarray:
    """Flag samples at (or within ``margin_V`` of) a sensor's output rail.

    Parameters
    ----------
    volts : array_like, shape (N, K)
        Output voltages [V].
    rails : tuple (low_V, high_V), or array_like shape (K, 2)
        Output limits, one pair for all channels or one per channel [V]
        (e.g. ``ADXRS150.rails``).
    margin_V : float, optional
        A sample counts as saturated when ``volts <= low_V + margin_V`` or
        ``volts >= high_V - margin_V`` [V]. Default 0.05 V (≈ 4 °/s for the
        ADXRS150; a few ADC steps of a 12-bit 5 V converter).

    Returns
    -------
    ndarray of bool, shape (N, K)
        True where the channel is saturated. NaN samples are False (they are
        missing, not saturated).

    Examples
    --------
    >>> import numpy as np
    >>> from imubio.sensor import ADXRS150, saturation_mask
    >>> saturation_mask(np.array([[2.5, 4.74], [0.25, 3.0]]), ADXRS150.rails)
    array([[False,  True],
           [ True, False]])
    """
    v = np.atleast_2d(np.asarray(volts, dtype=float))
    r = np.asarray(rails, dtype=float)
    if r.shape == (2,):
        low, high = r[0], r[1]
    elif r.shape == (v.shape[1], 2):
        low, high = r[:, 0], r[:, 1]
    else:
        raise DegenerateInputError(
            f"rails has shape {r.shape}; expected (2,) = (low_V, high_V) or ({v.shape[1]}, 2)"
        )
    if np.any(np.asarray(low) >= np.asarray(high)):
        raise DegenerateInputError(f"rails must satisfy low_V < high_V; got {r.tolist()}")
    with np.errstate(invalid="ignore"):
        return (v <= low + margin_V) | (v >= high - margin_V)



def flat_top_mask(values: np.ndarray, min_run: int = 5, centre: float = 0.0,
                  floor: float = 0.0) -> np.ndarray:
    """Flag clipping wherever it happens: runs of one repeated value at a channel's extreme.

    A channel clipped by its amplifier or converter repeats one output code at the
    largest (or smallest) value of the recording; live signal, with noise, does not
    repeat its extreme for long. This finds clipping at rails that differ from the
    datasheet's (a unit's own clamp, a logger's range) without knowing them.

    Parameters
    ----------
    values : array_like, shape (N, K)
        Raw outputs of K channels (any unit).
    min_run : int, optional
        Fewest repeated samples that count as clipped.
    centre, floor : float, optional
        Only runs at least ``floor`` away from ``centre`` count (e.g. the zero output and
        80 % of the full-scale output swing): clipping happens near full scale, while a
        quiet, finely quantised channel may repeat its extreme code anywhere.

    Returns
    -------
    ndarray of bool, shape (N, K)

    Examples
    --------
    >>> import numpy as np
    >>> x = np.array([0.1, 0.4, 0.9, 0.9, 0.9, 0.9, 0.9, 0.3, -0.2])[:, None]
    >>> flat_top_mask(x).ravel().astype(int).tolist()
    [0, 0, 1, 1, 1, 1, 1, 0, 0]
    """
    v = np.atleast_2d(np.asarray(values, dtype=float))
    out = np.zeros(v.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        for k in range(v.shape[1]):  # a loop over channels, not samples
            col = v[:, k]
            if not np.isfinite(col).any():
                continue
            at_edge = ((col == np.nanmax(col)) | (col == np.nanmin(col))) & (np.abs(col - centre) >= floor)
            for start, stop in zip(*true_runs(at_edge), strict=True):
                if stop - start >= min_run:
                    out[start:stop, k] = True
    return out

def saturated_samples(accel_raw: np.ndarray, gyro_raw: np.ndarray, accel_spec: AnalogSensorSpec,
                      gyro_spec: AnalogSensorSpec, fs: float) -> np.ndarray:
    """Samples at which a gyro or accelerometer channel is at its rail or clipped flat.

    A sample is flagged when any channel lies within 1.1 % of its output swing of a rail
    (0.05 V of the 0.25–4.75 V swing of the ADXL203 / ADXRS150), or sits in a run of one
    repeated extreme value beyond 80 % of full scale (:func:`flat_top_mask`, at least
    5 samples or 10 ms).

    Parameters
    ----------
    accel_raw, gyro_raw : ndarray, shape (N, 3) — outputs in the specs' units
    accel_spec, gyro_spec : AnalogSensorSpec — the channels' rails, zero and full scale
    fs : float — sample rate [Hz]

    Returns
    -------
    ndarray of bool, shape (N,)

    Examples
    --------
    >>> import numpy as np
    >>> gyro = np.full((4, 3), 2.5); gyro[2, 0] = 4.75          # one sample at the upper rail
    >>> saturated_samples(np.full((4, 3), 2.5), gyro, ADXL203, ADXRS150, 500.0).tolist()
    [False, False, True, False]
    """
    flagged = np.zeros(len(gyro_raw), dtype=bool)
    for raw, spec in ((gyro_raw, gyro_spec), (accel_raw, accel_spec)):
        margin = 0.011 * (spec.rails[1] - spec.rails[0])  # 0.05 V of a 0.25–4.75 V swing
        flagged |= saturation_mask(raw, spec.rails, margin_V=margin).any(axis=1)
        full_swing = 0.8 * spec.full_scale * spec.nominal_sensitivity
        flagged |= flat_top_mask(raw, min_run=max(5, int(0.01 * fs)), centre=spec.nominal_zero,
                                 floor=full_swing).any(axis=1)
    return flagged


def filter_lag_s(spec: AnalogSensorSpec) -> float:
    """Low-frequency group delay of the sensor's single-pole output filter.

    A first-order low-pass ``H(s) = 1 / (1 + s τ)`` with τ = 1/(2π f₋₃dB) delays
    signals well below its corner by τ.

    Parameters
    ----------
    spec : AnalogSensorSpec
        Sensor model; uses ``spec.bandwidth_hz`` [Hz].

    Returns
    -------
    float
        Delay of the output behind the input [s].

    Examples
    --------
    >>> from imubio.sensor import ADXRS150, filter_lag_s
    >>> round(filter_lag_s(ADXRS150) * 1e3, 3)    # ms
    3.979
    """
    if not spec.bandwidth_hz > 0:
        raise DegenerateInputError(f"{spec.name}: bandwidth_hz must be > 0; got {spec.bandwidth_hz}")
    return 1.0 / (2.0 * np.pi * spec.bandwidth_hz)
