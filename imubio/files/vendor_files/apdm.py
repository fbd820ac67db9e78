"""APDM Opal HDF5 files (format 5: ``/Sensors/<id>/...``): one sensor, in SI on its own clock
(µs since the epoch), chosen by its id or label."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imubio.errors import LabelError, TableError
from imubio.files.vendor_files.clock import RATE_AGREEMENT, place_on_counter, rate_and_index
from imubio.files.vendor_files.layouts import Vendor, VendorRecording

__all__ = ["read_apdm"]


def read_apdm(path: Path, spec: Vendor, device: str | None, rate_hz) -> VendorRecording:
    import h5py  # here, not at the top: a study of text exports never pays its ~0.6 s

    try:
        fh = h5py.File(path, "r")
    except OSError as err:
        raise TableError(f"{path}: not an HDF5 file ({err}); APDM's CSV export is read as source = \"csv\"") from None
    with fh:
        if "Sensors" not in fh:
            raise TableError(f"{path}: no /Sensors group, so not an APDM file of format 5 (Mobility Lab, "
                             "Moveo Explorer); it has " + ", ".join(fh.keys()))
        ids = list(fh["Sensors"].keys())
        labels = {i: _attr_text(fh["Sensors"][i].get("Configuration"), "Label 0") for i in ids}
        chosen = [i for i in ids if device is None or device.lower() in (i.lower(), (labels[i] or "").lower())]
        if len(chosen) != 1:
            listed = ", ".join(f"{i} ({labels[i]})" if labels[i] else i for i in ids)
            what = (f"no sensor {device!r}" if device is not None and not chosen
                    else f"{len(chosen)} sensors")
            raise LabelError(f"{path}: {what} among {listed}; set imu.device to one sensor's id or label")
        grp = fh["Sensors"][chosen[0]]
        parts = {}
        for name in ("Accelerometer", "Gyroscope", "Time"):
            if name not in grp:
                raise TableError(f"{path}: /Sensors/{chosen[0]} has no {name} dataset; it has {', '.join(grp.keys())}")
            parts[name] = np.asarray(grp[name][()], dtype=np.float64)
        stated = _attr_number(grp.get("Configuration"), "Sample Rate")
    t = parts["Time"] * 1e-6  # µs since the epoch
    for name in ("Accelerometer", "Gyroscope"):
        if parts[name].shape != (len(t), 3):
            raise TableError(f"{path}: /Sensors/{chosen[0]}/{name} has shape {parts[name].shape}, expected "
                             f"({len(t)}, 3) like its Time")
    step = np.diff(t)
    if step.size == 0 or not (step > 0).all():
        raise TableError(f"{path}: /Sensors/{chosen[0]}/Time does not increase")
    fs, index = rate_and_index(t)
    for given, what in ((stated, "its Configuration's Sample Rate"), (rate_hz, "imu.rate_hz")):
        if given is not None and abs(fs - given) > RATE_AGREEMENT * given:
            raise TableError(f"{path}: {what} is {given:g} Hz but its Time steps at {fs:.6g} Hz")
    values, dropped = place_on_counter(path, np.hstack([parts["Accelerometer"], parts["Gyroscope"]]),
                                        index, t, fs)
    n = len(values)
    label = labels[chosen[0]]
    return VendorRecording(t[0] + np.arange(n) / fs, fs, values[:, :3], values[:, 3:],
                           (f"/Sensors/{chosen[0]}/Accelerometer", f"/Sensors/{chosen[0]}/Gyroscope"),
                           f"/Sensors/{chosen[0]}/Time (µs since the epoch)" + (f", {label}" if label else ""),
                           stated, None, dropped)


def _attr_text(group, name):
    if group is None or name not in group.attrs:
        return None
    value = group.attrs[name]
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        value = value.ravel()[0]
        value = value.decode("utf-8", "replace") if isinstance(value, bytes) else value
    return str(value)


def _attr_number(group, name):
    text = _attr_text(group, name)
    try:
        return float(text) if text is not None else None
    except ValueError:
        return None
