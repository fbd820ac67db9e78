"""Side-by-side timing of imubio.chains.orientation's filter wrappers against calling the filters directly.

Input: a whole BROAD recording — by default the suite's excerpt of trial
07_undisturbed_fast_rotation_B (``data/real/broad``, 30 s, 8571 samples at 285.7 Hz); give a
path to one of the benchmark's own ``.hdf5`` files (e.g. the full 184 s trial) to time that
instead. Pairs, timed in the same run:

- ``orientation_vqf`` (6-D, 9-D, offline 6-D) against ``vqf.VQF(Ts).updateBatch`` and
  ``vqf.offlineVQF`` on the same arrays;
- ``orientation_madgwick`` (6-D; 9-D with BROAD's best β = 0.12) against
  ``ahrs.filters.Madgwick`` (9-D: with the same start quaternion, then turned to ENU).

The wrapper adds input checks, a copy to contiguous float arrays and (9-D Madgwick) one
quaternion product; the ratio says what that costs. Each pair's quaternions are compared
too (they must be identical). Each timing is the best of ``REPEATS`` runs (wall clock,
``time.perf_counter``). Run: ``.venv/bin/python benchmarks/bench_orientation.py [file]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from ahrs.filters import Madgwick
from vqf import VQF, offlineVQF

from imubio import rotations
from imubio.chains import orientation

REPEATS = 3
DEFAULT = orientation.BROAD_FOLDER / "07_undisturbed_fast_rotation_B_imu.h5"


def best_time(func, repeats: int = REPEATS) -> tuple[float, np.ndarray]:
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = func()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(path: Path) -> None:
    tr = orientation.load_broad(path)
    g, a, m, fs = tr.gyr_S, tr.acc_S, tr.mag_S, tr.rate
    beta = orientation.BROAD_MADGWICK_GAIN
    q0 = orientation.initial_nwu(a[0], m[0])
    pairs = [
        ("VQF 6-D", lambda: orientation.orientation_vqf(g, a, fs),
         lambda: VQF(1 / fs).updateBatch(g, a)["quat6D"]),
        ("VQF 9-D", lambda: orientation.orientation_vqf(g, a, fs, m),
         lambda: VQF(1 / fs).updateBatch(g, a, m)["quat9D"]),
        ("VQF offline 6-D", lambda: orientation.orientation_vqf(g, a, fs, offline=True),
         lambda: offlineVQF(g, a, None, 1 / fs)["quat6D"]),
        ("Madgwick 6-D", lambda: orientation.orientation_madgwick(g, a, fs),
         lambda: Madgwick(gyr=g, acc=a, frequency=fs).Q),
        ("Madgwick 9-D", lambda: orientation.orientation_madgwick(g, a, fs, m, gain=beta),
         lambda: rotations.quat_multiply(orientation.Q_ENU_NWU,
                                         Madgwick(gyr=g, acc=a, mag=m, frequency=fs, gain=beta, q0=q0).Q)),
    ]
    print(f"{tr.name}: {len(g)} samples at {fs:.6g} Hz ({len(g) / fs:.1f} s), best of {REPEATS}")
    print(f"{'filter':<18}{'imubio [s]':>12}{'direct [s]':>12}{'ratio':>8}{'per s of data':>16}  same quaternions")
    for label, wrapped, direct in pairs:
        t_w, q_w = best_time(wrapped)
        t_d, q_d = best_time(direct)
        same = bool(np.array_equal(q_w, q_d))
        print(f"{label:<18}{t_w:>12.4f}{t_d:>12.4f}{t_w / t_d:>8.2f}{t_w / (len(g) / fs) * 1e3:>13.2f} ms  {same}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT)
