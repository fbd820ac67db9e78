"""Side-by-side timing of imubio.kinematics.angular_velocity against its peers.

Input: a 1-hour session at 500 Hz (1.8 M quaternions) of smooth analytic thigh-like
motion (yaw about G's z, then pitch about the moved x, both sinusoidal), for which
the exact omega_B is known. Peers, timed in the same run:

- scipy ``RotationSpline(t, rotations)(t, 1)`` (body-frame rate): it is far too slow for
  1.8 M samples, so it is timed on a contiguous subset and the time scaled linearly
  to 1.8 M (its cost is linear in N; the scaled figure is labelled as such);
- scikit-kinematics ``quat.calc_angvel`` if installed (it is not in environment.txt;
  the row is skipped otherwise);
- imubio's own ``method="quaternion_derivative"`` (the paper's 2 q* ⊗ q').

Each timing is the best of ``REPEATS`` runs (wall clock, ``time.perf_counter``).
Agreement is checked against the analytic omega_B and against RotationSpline on the
subset. Run: ``.venv/bin/python benchmarks/bench_angular_velocity.py``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial.transform import Rotation, RotationSpline

from imubio.kinematics import angular_velocity
from imubio.rotations import quat_multiply

FS = 500.0
N = 1_800_000  # one hour at 500 Hz
N_SPLINE = 50_000  # RotationSpline subset (then scaled to N)
REPEATS = 3


def motion(n: int, fs: float):
    """q_G_B = Rz(a) Rx(b) and its exact omega_B (rad/s)."""
    t = np.arange(n) / fs
    a = 0.8 * np.sin(2 * np.pi * 0.7 * t)
    b = 0.5 * np.sin(2 * np.pi * 1.1 * t + 0.3)
    ad = 0.8 * 2 * np.pi * 0.7 * np.cos(2 * np.pi * 0.7 * t)
    bd = 0.5 * 2 * np.pi * 1.1 * np.cos(2 * np.pi * 1.1 * t + 0.3)
    qa = np.stack([np.cos(a / 2), 0 * a, 0 * a, np.sin(a / 2)], axis=1)
    qb = np.stack([np.cos(b / 2), np.sin(b / 2), 0 * b, 0 * b], axis=1)
    q = quat_multiply(qa, qb)
    omega_B = np.stack([bd, ad * np.sin(b), ad * np.cos(b)], axis=1)
    return t, q, omega_B


def best_time(func, repeats: int = REPEATS) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = func()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    t, q, omega_B = motion(N, FS)
    # random sign flips, as a real quaternion stream from a conversion has
    rng = np.random.default_rng(0)
    q = q * np.where(rng.random(N) < 0.5, -1.0, 1.0)[:, None]

    rows = []
    t_ours, w_ours = best_time(lambda: angular_velocity(q, FS, "body"))
    rows.append(("imubio angular_velocity (increment, default)", t_ours, "measured"))
    t_o4, w_o4 = best_time(lambda: angular_velocity(q, FS, "body", order=4))
    rows.append(("imubio angular_velocity (increment, order=4)", t_o4, "measured"))
    t_qd, w_qd = best_time(lambda: angular_velocity(q, FS, "body", method="quaternion_derivative"))
    rows.append(("imubio angular_velocity (quaternion_derivative)", t_qd, "measured"))

    sub = slice(0, N_SPLINE)
    rot_sub = Rotation.from_quat(q[sub], scalar_first=True)
    t_sp_sub, w_sp = best_time(lambda: RotationSpline(t[sub], rot_sub)(t[sub], 1), repeats=1)
    rows.append(("scipy RotationSpline(t, 1)", t_sp_sub * N / N_SPLINE,
                 f"scaled from {N_SPLINE} samples ({t_sp_sub:.2f} s)"))

    try:
        from skinematics import quat as skquat  # not pinned; optional peer
    except ImportError:
        skquat = None
    if skquat is not None:
        t_sk, _ = best_time(lambda: skquat.calc_angvel(q, FS))
        rows.append(("scikit-kinematics quat.calc_angvel", t_sk, "measured"))

    print(f"angular velocity of {N:,} quaternions at {FS:.0f} Hz (best of {REPEATS})")
    print(f"{'implementation':50s} {'time [s]':>9s} {'ratio':>9s}  note")
    for name, sec, note in rows:
        print(f"{name:50s} {sec:9.3f} {sec / t_ours:9.1f}  {note}")

    inner = slice(2, -2)
    err = np.abs(w_ours - omega_B)[inner].max()
    err_o4 = np.abs(w_o4 - omega_B)[inner].max()
    err_qd = np.abs(w_qd - omega_B)[inner].max()
    err_sp = np.abs(w_sp - omega_B[sub])[10:-10].max()
    diff_sp = np.abs(w_sp - w_ours[sub])[10:-10].max()
    print()
    print("agreement (max abs, interior samples) [rad/s]:")
    print(f"  imubio increment vs analytic omega_B            {err:.2e}")
    print(f"  imubio increment order=4 vs analytic            {err_o4:.2e}")
    print(f"  imubio quaternion_derivative vs analytic        {err_qd:.2e}")
    print(f"  scipy RotationSpline vs analytic (subset)        {err_sp:.2e}")
    print(f"  imubio vs scipy RotationSpline (subset)          {diff_sp:.2e}")
    print(f"  peak |omega_B|                                   {np.abs(omega_B).max():.2f}")
    # expected truncation error of the second-order stencil: h^2/6 max|third derivative
    # of the rotation vector| <~ 400 rad/s^3 for this motion (see tests) -> 2.7e-4 rad/s
    bound = 400 / 6 / FS**2
    ok = err < bound and diff_sp < bound and err_o4 < bound / 100 and t_ours < 0.3
    print(f"\ndefault under 0.3 s, errors within the h^2 truncation bound {bound:.1e} rad/s "
          f"(order=4 within 1/100 of it): {'yes' if ok else 'NO'}")


if __name__ == "__main__":
    main()
