"""Reading one sensor of a vendor's file (:func:`read_vendor`), and telling which vendor's
layout a file has (:func:`match_vendor`, for ``imubio inspect``)."""

from __future__ import annotations

import re
from pathlib import Path

from imubio.errors import CSVError, TableError
from imubio.files.vendor_files.apdm import read_apdm
from imubio.files.vendor_files.layouts import TIME_COLUMN, VENDORS, VendorRecording, column_key
from imubio.files.vendor_files.text import read_text

__all__ = ["read_vendor", "match_vendor"]


def read_vendor(path: str | Path, vendor: str, *, device: str | None = None,
                accel_channels: tuple[str, ...] | None = None, gyro_channels: tuple[str, ...] | None = None,
                accel_units: str | None = None, gyro_units: str | None = None,
                rate_hz: float | None = None, sync_column: str | None = None) -> VendorRecording:
    """Read one sensor of a vendor's IMU file (see :data:`VENDORS`), in SI on the file's clock.

    Parameters
    ----------
    path : path — the file
    vendor : str — a key of :data:`VENDORS`
    device : str, optional — the sensor within a file of several (APDM's id or label, a
        Delsys sensor's name): a text its columns' names (or APDM's group) hold
    accel_channels, gyro_channels : three names each, optional — instead of the vendor's
    accel_units, gyro_units : str, optional — the channels' units where the file does not state
        them (default the vendor's); a file that states others is refused
    rate_hz : float, optional — the rate, where neither header nor clock gives it
    sync_column : str, optional — a column holding a sync pulse the optical system also
        recorded (``imu.sync_column``), returned as ``VendorRecording.sync``

    Raises
    ------
    CSVError, TableError
        The file does not fit the layout: no row of names, a counter that jumps backwards
        other than by its wrap, a header rate that disagrees with the clock, a line cut short.
    LabelError
        A channel is not in the file, or several sensors match and no ``device`` picks one.
    """
    path = Path(path)
    if vendor not in VENDORS:
        raise CSVError(f"imu.source = {vendor!r} is not a vendor imubio reads; expected one of "
                       f"{', '.join(VENDORS)} (or 'csv' with an [imu.layout])")
    spec = VENDORS[vendor]
    if not path.is_file():
        raise CSVError(f"{path}: no such file")
    if spec.kind == "hdf5":
        if sync_column is not None:
            raise TableError(f"{path}: imu.sync_column is read from text files; an APDM file's clock is "
                             "found from |ω| (leave imu.sync_column out) or given as imu.time_offset_s")
        return read_apdm(path, spec, device, rate_hz)
    return read_text(path, spec, device, accel_channels or spec.accel, gyro_channels or spec.gyro,
                      accel_units, gyro_units, rate_hz, sync_column)


def match_vendor(path: str | Path) -> str | None:
    """The vendor whose layout ``path`` looks like, or None (for ``imubio inspect``)."""
    path = Path(path)
    if path.suffix.lower() in (".h5", ".hdf5"):
        try:
            import h5py  # only for an HDF5 file: the text case does without its ~0.6 s

            with h5py.File(path, "r") as fh:
                return "apdm" if "Sensors" in fh else None
        except OSError:
            return None
    try:
        head = path.read_text(encoding="utf-8-sig", errors="replace").splitlines()[:60]
    except OSError:
        return None
    text = "\n".join(head)
    key = column_key(text)
    if any(TIME_COLUMN.match(c.strip()) for ln in head for c in re.split(r"[,;\t]", ln)) and "acc" in key:
        return "delsys"
    if "accellnx" in key or "timestampunix" in key:
        return "shimmer"
    if "sampletimefine" in key or "packetcounter" in key:
        if any(t.lstrip().startswith("//") for t in head) or "\t" in text:
            return "xsens_mt"
        return "xsens_dot"
    return None
