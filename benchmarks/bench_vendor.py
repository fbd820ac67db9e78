"""Side-by-side: imubio.files.vendor_files.read_vendor against OpenSim's XsensDataReader.

Writes a synthetic 10-minute Xsens MT Manager export (one sensor at 100 Hz: tab-separated,
``//`` comment lines, PacketCounter, SampleTimeFine, accelerometer, gyro, quaternion) to a
temporary folder, reads it with

* ``imubio.files.vendor_files.read_vendor(path, "xsens_mt")`` (pandas' C parser, SI arrays),
* OpenSim 4.6's ``XsensDataReader`` (its tables of Vec3 and quaternions),

checks that both give the same accelerometer and gyro values, and prints the best of
``--repeat`` wall-clock times and the ratio. Without ``opensim`` installed, only imubio's
time is printed. Run from anywhere: ``.venv/bin/python benchmarks/bench_vendor.py``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's imubio, even without an install

from imubio.files.vendor_files import read_vendor  # noqa: E402
from tests import vendor_layouts  # noqa: E402


def best_of(repeat: int, fn):
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def read_with_opensim(osim, folder: Path, stem: str) -> tuple[np.ndarray, np.ndarray]:
    settings = osim.XsensDataReaderSettings()
    settings.append_ExperimentalSensors(osim.ExperimentalSensor(stem, "thigh"))
    settings.set_trial_prefix("")
    reader = osim.XsensDataReader(settings)
    tables = reader.read(str(folder) + "/")
    out = []
    for table in (reader.getLinearAccelerationsTable(tables), reader.getAngularVelocityTable(tables)):
        rows = table.getNumRows()
        out.append(np.array([[table.getRowAtIndex(k)[0][j] for j in range(3)] for k in range(rows)]))
    return out[0], out[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    fs = 100.0
    rng = np.random.default_rng(0)
    n = int(args.seconds * fs)
    t = np.arange(n) / fs
    accel, gyro = rng.normal(0, 3, (n, 3)), rng.normal(0, 1, (n, 3))
    with tempfile.TemporaryDirectory() as tmp:
        stem = "trial_00B4A1C2"
        path = Path(tmp) / f"{stem}.txt"
        vendor_layouts.xsens_mt(path, t + 1.0, accel, gyro, fs)
        size = path.stat().st_size / 1e6
        t_ours, ours = best_of(args.repeat, lambda: read_vendor(path, "xsens_mt"))
        print(f"{args.seconds:g} s at {fs:g} Hz ({size:.1f} MB): imubio read_vendor {t_ours * 1e3:.0f} ms")
        try:
            import opensim as osim
        except ImportError:
            print("opensim is not installed: no peer to compare with")
            return
        t_osim, (acc, gyr) = best_of(args.repeat, lambda: read_with_opensim(osim, Path(tmp), stem))
        assert np.array_equal(acc, ours.accel) and np.array_equal(gyr, ours.gyro), "the readers disagree"
        print(f"OpenSim XsensDataReader {t_osim * 1e3:.0f} ms (tables to numpy included); "
              f"imubio is {t_osim / t_ours:.1f}x faster; the values are identical")


if __name__ == "__main__":
    main()
