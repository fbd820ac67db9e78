"""What each vendor's IMU file holds: its channels' names, clock and units (:data:`VENDORS`),
and the record every vendor's file is read into (:class:`VendorRecording`).

Column names are compared by :func:`column_key` (lower case, alphanumerics only), so
Shimmer's ``Shimmer_8A3E_Accel_LN_X_CAL`` and Delsys' ``Thigh (3): ACC.X 3 (G)`` match the
names below. Where each layout was read from is in ``docs/vendor_files.md``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

__all__ = ["Vendor", "VENDORS", "VendorRecording", "column_key", "TIME_COLUMN"]

#: Delsys' time columns (``X[s]``), one before every signal.
TIME_COLUMN = re.compile(r"^x\s*\[s\]", re.IGNORECASE)


@dataclass(frozen=True)
class Vendor:
    """One vendor's layout: what names its channels and its clock, and in which units.

    ``accel`` / ``gyro``: the three channel names (x, y, z), matched case-insensitively
    against the end of each column's name with its non-alphanumerics dropped (Shimmer's
    ``Shimmer_8A3E_Accel_LN_X_CAL``, Delsys' ``Thigh (3): ACC.X 3 (G)``).
    ``clock``: ``(column, unit [s], wrap)`` candidates tried in order, or ``"per_signal"``
    (Delsys: a time column before every signal). ``rate_pattern``: the header line giving the
    rate. ``comment``: a prefix of comment lines anywhere.
    """

    name: str
    label: str
    accel: tuple[str, str, str]
    gyro: tuple[str, str, str]
    accel_units: str
    gyro_units: str
    kind: str = "table"
    clock: tuple = ()
    rate_pattern: str | None = None
    comment: str | None = None
    source: str = ""


VENDORS: dict[str, Vendor] = {v.name: v for v in (
    Vendor("xsens_mt", "Xsens MT Manager export (.txt, one file per sensor)",
           ("Acc_X", "Acc_Y", "Acc_Z"), ("Gyr_X", "Gyr_Y", "Gyr_Z"), "m/s^2", "rad/s",
           clock=(("SampleTimeFine", 1e-4, 2.0 ** 32), ("PacketCounter", None, 2.0 ** 16)),
           rate_pattern=r"update\s*rate\s*[:=]?\s*([0-9.]+)\s*hz", comment="//",
           source="opensim-core XsensDataReader and its test files (MT Manager 4.x and 2020)"),
    Vendor("xsens_dot", "Movella DOT export (.csv)",
           ("Acc_X", "Acc_Y", "Acc_Z"), ("Gyr_X", "Gyr_Y", "Gyr_Z"), "m/s^2", "deg/s",
           clock=(("SampleTimeFine", 1e-6, 2.0 ** 32), ("PacketCounter", None, 2.0 ** 16)),
           rate_pattern=r"output\s*rate\s*[:=]?\s*,?\s*([0-9.]+)\s*hz",
           source="Movella DOT app and SDK exports (e.g. Allwillcome/XsensDot2Mtw4OpenSense)"),
    Vendor("apdm", "APDM Opal HDF5 (.h5, version 5: /Sensors/<id>/...)",
           ("Accelerometer",) * 3, ("Gyroscope",) * 3, "m/s^2", "rad/s", kind="hdf5",
           source="opensim-core APDMDataReader; scikit-digital-health io/apdm.py"),
    Vendor("delsys", "Delsys Trigno CSV export (a time column before every signal)",
           ("ACC X", "ACC Y", "ACC Z"), ("GYRO X", "GYRO Y", "GYRO Z"), "g", "deg/s",
           clock="per_signal", source="Trigno Discover / EMGworks CSV exports"),
    Vendor("shimmer", "Shimmer Consensys CSV (names, format and units rows)",
           ("Accel_LN_X_CAL", "Accel_LN_Y_CAL", "Accel_LN_Z_CAL"), ("Gyro_X_CAL", "Gyro_Y_CAL", "Gyro_Z_CAL"),
           "m/s^2", "deg/s", clock=(("Timestamp_Unix_CAL", 1e-3, None), ("Timestamp_CAL", 1e-3, None)),
           source="Shimmer Consensys CSV exports"),
)}


@dataclass(frozen=True)
class VendorRecording:
    """One sensor's samples from a vendor's file, in SI, on the file's own clock.

    Attributes
    ----------
    time : ndarray, shape (N,) — the file's clock [s] (unwrapped; epoch clocks as they are)
    fs : float — sampling rate [Hz]
    accel : ndarray, shape (N, 3) — specific force [m/s²], axes x, y, z of the sensor
    gyro : ndarray, shape (N, 3) — angular velocity [rad/s]
    columns : tuple of str — the file's columns read, accel then gyro
    clock : str — what the time came from (``"SampleTimeFine (100 µs ticks, unwrapped)"``)
    header_rate_hz : float or None — the rate the header states
    orientation : ndarray, shape (N, 4), or None — the vendor's own quaternion, w x y z
    dropped : int — packets missing from the counter (filled or NaN)
    """

    time: np.ndarray
    fs: float
    accel: np.ndarray
    gyro: np.ndarray
    columns: tuple[str, ...]
    clock: str
    header_rate_hz: float | None = None
    orientation: np.ndarray | None = None
    dropped: int = 0
    #: the sync (trigger) column asked for, on the same rows, as logged; None if none was asked
    sync: np.ndarray | None = None


def column_key(name: str) -> str:
    """A column's name as vendors' names are compared: lower case, alphanumerics only.

    >>> column_key("Thigh (3): ACC.X 3 (G)")
    'thigh3accx3g'
    """
    return re.sub(r"[^0-9a-z]", "", name.lower())
