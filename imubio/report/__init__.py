"""How notebooks print: one formatter, fixed precision, so stored outputs never drift.

``open_study()`` is the one setup call at the top of every notebook: print options, the
figure style, and the study named by ``$IMUBIO_STUDY``. ``fmt`` formats one number with
its unit.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from imubio.chains import chain_cache
from imubio.report import figures
from imubio.study import load_study
from imubio.units import STANDARD_GRAVITY

#: Significant digits of every printed number.
DIGITS = 5


def setup() -> None:
    """Fix print options (NumPy, pandas) and the figure style for a notebook."""
    np.set_printoptions(precision=DIGITS, suppress=True, floatmode="maxprec", linewidth=100)
    pd.set_option("display.float_format", lambda v: f"{v:.{DIGITS}g}")
    pd.set_option("display.width", 120)
    pd.set_option("display.max_columns", 20)
    figures.apply_style()


def open_study(path=None):
    """Set up a notebook and open its study: ``(study, truth)``.

    Fixes print options and the figure style (:func:`setup`), loads the study named by
    ``path``, else by ``$IMUBIO_STUDY``, else ``data/study.toml``, and prints which one
    it is and whether it has ground truth (the twin's; a lab's own study has none and
    its validation cells skip).
    """

    setup()
    study = load_study(path)
    truth = study.truth()
    print(f"study: {study.name}")
    print(f"ground truth: {'yes (digital twin)' if truth else 'none - validation cells will be skipped'}")
    return study, truth


def chain_result(study):
    """``pipeline.run(study)``, computed once per ``imubio run`` / ``make reproduce`` and shared by
    its notebooks (:mod:`imubio.chains.chain_cache`); a notebook opened on its own computes it."""
    return chain_cache.chain_result(study)


def clocks(result) -> str:
    """Which clock each trial's IMU was on: one line for a study on one clock, else a line a trial."""
    own = {name: imu.clock for name, imu in result.imu.items() if imu.clock_offset_s is not None}
    if not own:
        return "IMU clock: the optical system's, in every trial (imu.clock = \"optical\")"
    return "\n".join(f"IMU clock, {name}: {how}" for name, how in own.items())


def fmt(value: float, unit: str = "", digits: int = DIGITS) -> str:
    """One number with its unit, at fixed significant digits.

    Examples
    --------
    >>> fmt(0.000123456, "rad")
    '0.00012346 rad'
    >>> fmt(12.0, "°/s")
    '12 °/s'
    """
    text = f"{value:.{digits}g}"
    return f"{text} {unit}".rstrip()


def accel_table(calibrations: dict, units: str = "V") -> pd.DataFrame:
    """Accelerometer zeros and sensitivities per method, headed in the IMU's ``units`` (01).

    ``calibrations`` maps a method name to its ``SensorCalibration``. Volts are shown as
    the datasheet does (V, mV/g); an IMU in SI units shows zeros in m/s² and plain gains.
    """
    heads, scale = {"V": (("zero [V]", "sensitivity [mV/g]"), STANDARD_GRAVITY * 1e3),
                    "counts": (("zero [counts]", "sensitivity [counts/g]"), STANDARD_GRAVITY)}.get(
        units, (("zero [m/s²]", "gain [1]"), 1.0))  # in SI the gain is a plain ratio
    return pd.DataFrame({
        (m, q): v for m, cal in calibrations.items() for q, v in (
            (heads[0], cal.accel.zero_V),
            (heads[1], cal.accel.sensitivity * scale))
    }, index=pd.Index(list("xyz"), name="axis"))


def gyro_table(sensor_cal, units: str = "V") -> pd.DataFrame:
    """Gyro zeros, sensitivities, misalignment and g-sensitivity, headed in ``units`` (01).

    In volts as the datasheet (V, mV/(°/s)); an IMU in SI units shows its zero in rad/s
    and its gain as a plain ratio.
    """
    table = sensor_cal.summary()[["gyro_zero_V", "gyro_sensitivity_mV_per_dps",
                                  "gyro_misalignment_deg", "gyro_g_sensitivity_dps_per_g"]]
    if units == "V":
        return table
    if units == "counts":
        return table.assign(gyro_sensitivity_mV_per_dps=sensor_cal.gyro.sensitivity * np.pi / 180).rename(
            columns={"gyro_zero_V": "gyro_zero_counts", "gyro_sensitivity_mV_per_dps": "gyro_counts_per_dps"})
    return table.assign(gyro_sensitivity_mV_per_dps=sensor_cal.gyro.sensitivity).rename(
        columns={"gyro_zero_V": "gyro_zero_radps", "gyro_sensitivity_mV_per_dps": "gyro_gain"})
