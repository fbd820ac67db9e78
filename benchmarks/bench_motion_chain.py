"""The motion chain (``pipeline.run`` with ``[alignment] method = "motion"``) against a plain
numpy/scipy chain on the same 22-trial study, timed side by side.

The study: the two BROAD excerpts shipped in ``data/real/broad`` (IMU HDF5 + OptiTrack pose
CSV, 285.7 Hz, 30 s each), each cut into 11 windows that start 0, 0.25, … 2.5 s into it and
run to its end (27.5–30 s; the movement starts 5 s in), written to a temporary folder under
their own names with the shipped study file's keys: 22 trials, 10.6 min of data. (BROAD's 22
original trials are 3–4 min each; only these two excerpts ship.)

Timed, best of ``REPEATS`` (wall clock; the two take turns), both from the files:

- ``pipeline.run`` on the study: per trial the IMU and pose files read, the motion checks,
  ω_B from the quaternions, the lag on |ω| and again on three axes, R_B_S with its block
  covariance and split halves, Winter's residual analysis for the common low-pass, the four
  stages;
- a plain chain written here: the same files read (h5py, pandas), ω_B by scipy ``Rotation``
  (rotation vector between neighbouring samples), the gyro put on the optical clock by
  ``np.interp``, the lag from the normalised cross-correlation of |ω| (±``max_delay_s``,
  parabolic peak), R_B_S by Kabsch/SVD (``Rotation.align_vectors`` on the centred vectors at
  that lag), and one common Butterworth low-pass (``sosfiltfilt``) of both at the cut-off
  the chain chose, RMSE of |ω| after it.

Printed: both times (wall clock and the process's CPU time, which a busy machine
sways less) and their ratios, and how far the two chains' numbers are apart (R_B_S
in degrees, the lag in ms, the low-passed |ω| RMSE in °/s). Run: ``python
benchmarks/bench_motion_chain.py``.
"""

from __future__ import annotations

import re
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
from scipy import signal
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from imubio.chains import pipeline  # noqa: E402
from imubio.study import load_study  # noqa: E402

REPEATS = 3
BROAD = ROOT / "data" / "real" / "broad"
STEMS = ("07_undisturbed_fast_rotation_B", "24_disturbed_tapping_A")
WINDOWS = 11


def write_study(folder: Path) -> Path:
    """22 trials cut from the two BROAD excerpts (see the module docstring); the study file."""
    entries = []
    for stem in STEMS:
        with h5py.File(BROAD / f"{stem}_imu.h5") as f:
            fs = float(f.attrs["sampling_rate"])
            acc, gyr = f["imu_acc"][:], f["imu_gyr"][:]
        pose = pd.read_csv(BROAD / f"{stem}_pose.csv")
        for k in range(WINDOWS):
            start, name = int(round(0.25 * k * fs)), f"{stem}_w{k:02d}"
            with h5py.File(folder / f"{name}_imu.h5", "w") as f:
                f["imu_acc"], f["imu_gyr"] = acc[start:], gyr[start:]
                f.attrs["sampling_rate"] = fs
            window = pose.iloc[start:].copy()
            window["time_s"] = np.arange(len(window)) / fs
            window.to_csv(folder / f"{name}_pose.csv", index=False, float_format="%.10f")
            entries.append(f'{{ hdf5 = "{name}_imu.h5", pose = "{name}_pose.csv", name = "{name}" }}')
    text = re.sub(r"files = \[.*\]", "files = [\n  " + ",\n  ".join(entries) + ",\n]",
                  (BROAD / "study_07.toml").read_text())
    (folder / "study.toml").write_text(text)
    return folder / "study.toml"


def plain_trial(imu_file: Path, pose_file: Path, max_lag_s: float, cutoff_hz: float) -> dict:
    """The plain chain on one trial: lag on |ω|, Kabsch, one common low-pass."""
    with h5py.File(imu_file) as f:
        gyr, fs_imu = f["imu_gyr"][:], float(f.attrs["sampling_rate"])
    pose = pd.read_csv(pose_file)
    t = pose["time_s"].to_numpy()
    fs = 1.0 / np.median(np.diff(t))
    rot = Rotation.from_quat(pose[["qx", "qy", "qz", "qw"]].to_numpy())  # scipy: scalar last
    phi = (rot[:-1].inv() * rot[1:]).as_rotvec() * fs  # body frame, between neighbours
    w_B = np.vstack([phi[:1], 0.5 * (phi[:-1] + phi[1:]), phi[-1:]])
    t_imu = np.arange(len(gyr)) / fs_imu

    def gyro_at(times):
        return np.stack([np.interp(times, t_imu, gyr[:, k]) for k in range(3)], axis=1)

    # lag: normalised cross-correlation of |ω| within ±max_lag_s, parabolic peak
    m = int(np.ceil(max_lag_s * fs))
    a = np.linalg.norm(w_B, axis=1)[m:-m]
    a = a - a.mean()
    b = np.linalg.norm(gyro_at(t), axis=1)
    b = b - b.mean()
    c = signal.correlate(b, a, mode="valid") / np.sqrt(
        np.sum(a * a) * signal.correlate(b * b, np.ones_like(a), mode="valid"))
    k = int(np.argmax(c))
    lag = (k - m + 0.5 * (c[k - 1] - c[k + 1]) / (c[k - 1] - 2 * c[k] + c[k + 1])) / fs
    # R_B_S: Kabsch on the centred vectors at that lag (gyro samples inside its span)
    g = gyro_at(t + lag)
    ok = (t + lag >= t_imu[0]) & (t + lag <= t_imu[-1])
    R_B_S = Rotation.align_vectors(w_B[ok] - w_B[ok].mean(axis=0),
                                   g[ok] - g[ok].mean(axis=0))[0].as_matrix()
    bias = g[ok].mean(axis=0) - R_B_S.T @ w_B[ok].mean(axis=0)
    # one common low-pass (-3 dB at cutoff_hz after both passes, as imubio's), |ω| RMSE
    design = fs / np.pi * np.arctan(np.tan(np.pi * cutoff_hz / fs) / (np.sqrt(2) - 1) ** 0.25)
    sos = signal.butter(2, design, fs=fs, output="sos")
    w_imu = signal.sosfiltfilt(sos, gyro_at(t + lag)[ok] - bias, axis=0) @ R_B_S.T
    w_ref = signal.sosfiltfilt(sos, w_B[ok], axis=0)
    rmse = np.sqrt(np.mean((np.linalg.norm(w_imu, axis=1) - np.linalg.norm(w_ref, axis=1)) ** 2))
    return {"R_B_S": R_B_S, "lag_s": lag, "rmse_norm_deg_s": np.degrees(rmse)}


def best_times(*funcs):
    """Best wall and CPU (``time.process_time``) time of each function over ``REPEATS``
    rounds, the functions taking turns in every round (so that a busy spell on a shared
    machine falls on both); the last outputs."""
    wall, cpu, outs = [np.inf] * len(funcs), [np.inf] * len(funcs), [None] * len(funcs)
    for _ in range(REPEATS):
        for i, func in enumerate(funcs):
            t0, c0 = time.perf_counter(), time.process_time()
            outs[i] = func()
            wall[i] = min(wall[i], time.perf_counter() - t0)
            cpu[i] = min(cpu[i], time.process_time() - c0)
    return wall, cpu, outs


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="imubio-bench-motion-") as tmp:
        study = load_study(write_study(Path(tmp)))
        cutoffs = dict(pipeline.run(study).cutoff_hz)  # the plain chain filters at the same cut-off
        (t_chain, t_plain), (c_chain, c_plain), (result, plain) = best_times(
            lambda: pipeline.run(study),
            lambda: {rec.name: plain_trial(rec.hdf5, rec.pose, study.max_delay_s, cutoffs[rec.name])
                     for rec in study.sit_to_stand})
    minutes = sum(c.time[-1] - c.time[0] for c in result.comparisons.values()) / 60
    print(f"{len(plain)} trials cut from BROAD's two excerpts ({minutes:.1f} min at 285.7 Hz), "
          f"best of {REPEATS}:")
    print(f"  pipeline.run (motion chain) {t_chain:6.2f} s wall, {c_chain:6.2f} s CPU")
    print(f"  plain numpy/scipy chain     {t_plain:6.2f} s wall, {c_plain:6.2f} s CPU")
    print(f"  ratio chain/plain = {t_chain / t_plain:.2f}x wall, {c_chain / c_plain:.2f}x CPU")
    table = result.stage_table()
    d_rot = max(np.degrees(Rotation.from_matrix(result.alignments[n].R_B_S @ p["R_B_S"].T).magnitude())
                for n, p in plain.items())
    d_lag = max(abs(result.alignments[n].lag_s - p["lag_s"]) for n, p in plain.items()) * 1e3
    d_lag_norm = max(abs(result.alignments[n].lag_magnitude_s - p["lag_s"]) for n, p in plain.items()) * 1e3
    d_rmse = max(abs(table.loc[(n, "low-pass"), "rmse_|ω| [°/s]"] - p["rmse_norm_deg_s"])
                 for n, p in plain.items())
    print(f"  largest difference between the chains over the trials: R_B_S {d_rot:.3f}°, lag "
          f"{d_lag:.2f} ms (chain's three-axis lag; {d_lag_norm:.2f} ms its |ω| lag), low-passed "
          f"|ω| RMSE {d_rmse:.3f} °/s")


if __name__ == "__main__":
    main()
