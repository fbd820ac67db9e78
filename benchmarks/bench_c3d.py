"""Side-by-side: imubio.files.c3d.read_c3d against the c3d package and ezc3d.

Writes a synthetic 10-minute trial (40 markers at 100 Hz with 5 % gaps, 6 analog
channels at 500 Hz) to a temporary folder, reads it with

* ``imubio.files.c3d.read_c3d`` (one vectorised read of the data section),
* ``c3d.Reader(...).read_frames()`` iterated to the end (frames stacked),
* ``ezc3d.c3d(path)``,

checks that the three give identical values (points in metres, NaN pattern,
analog channels), and prints the best of ``--repeat`` wall-clock times and the
ratios. Run from anywhere: ``.venv/bin/python benchmarks/bench_c3d.py``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's imubio, even without an install

import c3d  # noqa: E402
import ezc3d  # noqa: E402

from imubio.files.c3d import Trial, read_c3d, write_c3d  # noqa: E402


def synthetic_trial(seconds: float = 600.0, n_markers: int = 40, n_analog: int = 6,
                    point_rate: float = 100.0, analog_rate: float = 500.0, seed: int = 0) -> Trial:
    rng = np.random.default_rng(seed)
    n = int(round(seconds * point_rate))
    t = np.arange(n) / point_rate
    base = rng.uniform(-1.0, 1.0, size=(1, n_markers, 3))
    points = base + 0.05 * np.sin(2 * np.pi * 0.5 * t)[:, None, None] + rng.normal(0, 1e-4, (n, n_markers, 3))
    points[rng.random((n, n_markers)) < 0.05] = np.nan
    n_a = int(round(seconds * analog_rate))
    analogs = 2.5 + 0.5 * rng.standard_normal((n_a, n_analog))
    return Trial(points, [f"M{i:02d}" for i in range(n_markers)], point_rate, analogs,
                 [f"IMU_{i}" for i in range(n_analog)], ["V"] * n_analog, analog_rate)


def read_with_c3d(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with open(path, "rb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3d.Reader(fh)
        pts, ans = [], []
        for _, p, a in reader.read_frames():
            pts.append(p)
            ans.append(a)
    pts = np.stack(pts)
    xyz = np.where(pts[:, :, 3:4] >= 0, pts[:, :, :3].astype(np.float64), np.nan) * 1e-3
    return xyz, np.concatenate([a.T for a in ans])


def read_with_ezc3d(path: Path) -> tuple[np.ndarray, np.ndarray]:
    e = ezc3d.c3d(str(path))
    return e["data"]["points"][:3].transpose(2, 1, 0) * 1e-3, e["data"]["analogs"][0].T


def best_time(fn, path: Path, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(path)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="timings per reader (best is kept)")
    ap.add_argument("--seconds", type=float, default=600.0, help="trial length [s]")
    args = ap.parse_args(argv)

    trial = synthetic_trial(args.seconds)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_c3d(Path(tmp) / "bench.c3d", trial, units="mm")
        size_mb = path.stat().st_size / 1e6
        t_imubio, ours = best_time(read_c3d, path, args.repeat)
        t_c3d, (c3d_pts, c3d_an) = best_time(read_with_c3d, path, args.repeat)
        t_ez, (ez_pts, ez_an) = best_time(read_with_ezc3d, path, args.repeat)

    # identical values: the three read the same float32 words; compare exactly
    # after the same mm -> m conversion (c3d gives float32, ezc3d float64)
    same_nan = np.array_equal(np.isnan(ours.points), np.isnan(ez_pts)) and \
        np.array_equal(np.isnan(ours.points), np.isnan(c3d_pts))
    d_ez = np.nanmax(np.abs(ours.points - ez_pts))
    d_c3d = np.nanmax(np.abs(ours.points - c3d_pts.astype(np.float64)))
    a_ez = np.abs(ours.analogs - ez_an).max()
    a_c3d = np.abs(ours.analogs - c3d_an).max()
    identical = same_nan and d_ez == 0 and a_ez == 0 and a_c3d == 0 and d_c3d < 1e-9

    n, m = trial.points.shape[:2]
    print(f"file: {n} frames x {m} markers @ {trial.point_rate:g} Hz, "
          f"{trial.analogs.shape[1]} analog @ {trial.analog_rate:g} Hz, {size_mb:.1f} MB")
    print(f"imubio.read_c3d      {t_imubio * 1e3:8.1f} ms")
    print(f"c3d.Reader frames    {t_c3d * 1e3:8.1f} ms   ratio c3d/imubio   {t_c3d / t_imubio:6.1f}x")
    print(f"ezc3d.c3d            {t_ez * 1e3:8.1f} ms   ratio ezc3d/imubio {t_ez / t_imubio:6.1f}x")
    print(f"values: NaN pattern equal {same_nan}; max |diff| points vs ezc3d {d_ez:.1e} m, "
          f"vs c3d {d_c3d:.1e} m; analogs vs ezc3d {a_ez:.1e}, vs c3d {a_c3d:.1e}")
    print("identical values:", identical)
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
