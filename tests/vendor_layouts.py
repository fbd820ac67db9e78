"""IMU recordings written out as each vendor's software lays them out (docs/vendor_files.md).

The tests make their own fixtures from the twin: ``write(vendor, path, t, accel, gyro)`` puts
samples in SI (time [s] on the IMU's own clock, specific force [m/s²], angular velocity
[rad/s], shapes (N,), (N, 3), (N, 3)) into the vendor's layout, in its units, with its
preamble, its clock (a wrapping counter, µs since power-on, ms since the epoch, a time
column per signal) and its quirks (comment lines, a units row, a trailing delimiter, another
sensor's columns beside). ``drop`` lists samples the logger lost (rows left out).
"""

from __future__ import annotations

import numpy as np

G = 9.80665
DEG = np.pi / 180


def _rows(*columns) -> np.ndarray:
    return np.column_stack(columns)


def _keep(n: int, drop) -> np.ndarray:
    keep = np.ones(n, bool)
    keep[list(drop)] = False
    return keep


def xsens_mt(path, t, accel, gyro, fs, *, drop=(), rate_line=True, sync=None):
    """MT Manager: ``//`` comment lines, tabs, PacketCounter (16 bit) and SampleTimeFine (10 kHz
    ticks of ``t``, 32 bit: it wraps every :data:`WRAP_S`), Acc in m/s², Gyr in rad/s, a quaternion;
    ``sync``: a ``SyncIn`` column of these values (a trigger input)."""
    n = len(t)
    keep = _keep(n, drop)
    ticks = np.round(t * 1e4).astype(np.int64) % 2 ** 32
    counter = (np.arange(n) + 65_000) % 2 ** 16
    head = ["// General information:", "//  MT Manager version: 2022.0.0", "//  XDA version: 2022.0.0",
            "// Device information:", "//  DeviceId: 00B4A1C2", "//  ProductCode: MTw2-3A7G6",
            "// Device settings:", "//  Filter Profile: human (46.1)"]
    if rate_line:
        head.insert(7, f"//  Update Rate: {fs:g}Hz")
    head += ["//  Option Flags: AHS Disabled, ICC Disabled", "// Coordinate system: ENU"]
    names = ["PacketCounter", "SampleTimeFine", "Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z",
             "Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"] + (["SyncIn"] if sync is not None else [])
    lines = head + ["\t".join(names)]
    for k in np.flatnonzero(keep):
        cells = [f"{counter[k]:05d}", f"{ticks[k]}"] + [f"{v:.6f}" for v in (*accel[k], *gyro[k])] + \
                ["1.000000", "0.000000", "0.000000", "0.000000"] + ([f"{sync[k]:g}"] if sync is not None else [])
        lines.append("\t".join(cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def xsens_dot(path, t, accel, gyro, fs, *, drop=()):
    """Movella DOT: a preamble of ``Key:,value`` lines, comma separated, SampleTimeFine the µs
    of ``t`` (32 bit: it wraps every :data:`WRAP_S`), Acc m/s², Gyr °/s."""
    n = len(t)
    keep = _keep(n, drop)
    us = np.round(t * 1e6).astype(np.int64) % 2 ** 32
    head = ["DeviceTag:,Thigh_R", "FirmwareVersion:,2.6.0", "AppVersion:,2023.6.0", "SyncStatus:,Synced",
            f"OutputRate:,{fs:g}Hz", "FilterProfile:,General", "Measurement Mode:,Custom Mode 4",
            "StartTime: ,2026-12-01 10:15:02.123"]
    names = ["PacketCounter", "SampleTimeFine", "Quat_W", "Quat_X", "Quat_Y", "Quat_Z",
             "Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z"]
    lines = head + [",".join(names)]
    for k in np.flatnonzero(keep):
        cells = [str(k % 2 ** 16), str(us[k]), "1", "0", "0", "0"] + [f"{v:.6f}" for v in accel[k]] + \
                [f"{v / DEG:.6f}" for v in gyro[k]]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def apdm(path, t, accel, gyro, fs, *, label="Right Thigh", sensor_id="XI-010203", other=True):
    """APDM Opal, format 5: /Sensors/<id>/{Accelerometer, Gyroscope, Time (µs since the epoch)},
    the rate and location in /Sensors/<id>/Configuration's attributes; a second sensor beside."""
    import h5py

    time_us = np.round(t * 1e6).astype(np.uint64)  # µs since the epoch: give t as such
    with h5py.File(path, "w") as fh:
        fh.attrs["FileFormatVersion"] = 5
        sensors = [(sensor_id, label, accel, gyro)]
        if other:
            sensors.append(("XI-999999", "Lumbar", accel[::-1] * 0.5, gyro[::-1] * 0.5))
        for sid, lab, a, g in sensors:
            grp = fh.create_group(f"Sensors/{sid}")
            grp["Accelerometer"] = a
            grp["Gyroscope"] = g
            grp["Time"] = time_us
            grp["Temperature"] = np.full(len(t), 31.5)
            cfg = grp.create_group("Configuration")
            cfg.attrs["Sample Rate"] = np.uint16(round(fs))
            cfg.attrs["Label 0"] = lab.encode()
            cfg.attrs["Timezone Offset"] = np.int16(1)


def delsys(path, t, accel, gyro, fs, *, semicolon=False, numbered=False):
    """Trigno: a preamble, then a time column ``X[s]`` before every signal; EMG at twice the
    IMU's rate (so its columns run longer and the IMU's end in empty cells), ACC in g, GYRO in
    °/s; ``semicolon``: the ``;`` and decimal-comma export of a European locale; ``numbered``:
    Trigno Discover's channel names (``Thigh (3): ACC.X 3 (G)``)."""
    sep = ";" if semicolon else ","
    t0 = t - t[0]  # Trigno's clock starts at 0 with the recording
    n = len(t0)
    t_emg = np.arange(2 * n) / (2 * fs)
    emg = 0.01 * np.sin(2 * np.pi * 50 * t_emg)
    cols = [("X[s]", t_emg), ("Thigh (1): EMG 1 (mV)", emg)]
    def name(kind, axis, k):
        return f"Thigh (3): {kind}.{axis} {k + 1} " if numbered else f"Thigh (1): {kind} {axis} "

    for axis, k in zip("XYZ", range(3), strict=True):
        cols += [("X[s]", t0), (name("ACC", axis, k) + "(G)", accel[:, k] / G)]
    for axis, k in zip("XYZ", range(3), strict=True):
        cols += [("X[s]", t0), (name("GYRO", axis, k + 3) + "(deg/s)", gyro[:, k] / DEG)]
    head = ["Application: Trigno Discover (1.6.2)", "Date/Time: 01/12/2026 10:15:02",
            f"Collection Length (seconds): {t0[-1]:.3f}", ""]
    lines = head + [sep.join(name for name, _ in cols)]
    for row in range(2 * n):
        cells = [(f"{v[row]:.6f}" if row < len(v) else "") for _, v in cols]
        if semicolon:
            cells = [c.replace(".", ",") for c in cells]
        lines.append(sep.join(cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def shimmer(path, t, accel, gyro, fs):
    """Consensys: ``"sep=,"``, a names row (the device in every name), a format row, a units
    row, a trailing delimiter on every line; time in ms since the epoch; accel m/s², gyro °/s."""
    dev = "Shimmer_8A3E"
    names = [f"{dev}_Timestamp_Unix_CAL"] + [f"{dev}_Accel_LN_{a}_CAL" for a in "XYZ"] + \
            [f"{dev}_Gyro_{a}_CAL" for a in "XYZ"] + [f"{dev}_Battery_CAL"]
    units = ["ms"] + ["m/(s^2)"] * 3 + ["deg/s"] * 3 + ["mV"]
    ms = t * 1e3  # ms since the epoch: give t as such
    lines = ['"sep=,"', ",".join(names) + ",", ",".join(["CAL"] * len(names)) + ",", ",".join(units) + ","]
    for k in range(len(t)):
        cells = [f"{ms[k]:.3f}"] + [f"{v:.6f}" for v in accel[k]] + [f"{v / DEG:.6f}" for v in gyro[k]] + ["3700"]
        lines.append(",".join(cells) + ",")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


#: The period of each layout's clock [s] (None: it does not wrap); Delsys' starts at 0 in every file.
WRAP_S = {"xsens_mt": 2 ** 32 * 1e-4, "xsens_dot": 2 ** 32 * 1e-6, "apdm": None, "delsys": None, "shimmer": None}
WRITERS = {"xsens_mt": xsens_mt, "xsens_dot": xsens_dot, "apdm": apdm, "delsys": delsys, "shimmer": shimmer}
SUFFIX = {"xsens_mt": ".txt", "xsens_dot": ".csv", "apdm": ".h5", "delsys": ".csv", "shimmer": ".csv"}


def write(vendor: str, path, t, accel, gyro, fs, **options) -> None:
    WRITERS[vendor](path, np.asarray(t, float), np.asarray(accel, float), np.asarray(gyro, float), fs, **options)
