"""A recording aligned from motion (05, 08): gyro against optical ω per axis, and the marker
cluster's deformation beside the |ω| error."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from imubio.report.figures.style import COLOURS
from imubio.report.figures.traces import trace
from imubio.signals import true_runs

__all__ = ['motion_omega', 'motion_rigidity']


def motion_omega(comparison, stage: str, start_s: float, stop_s: float, title: str):
    """Gyro against optical ω_B per axis and |ω| over a window (05), at one metric stage.

    ``comparison`` is an :class:`imubio.chains.motion.MotionComparison`; ``stage`` one of
    :data:`imubio.chains.motion.STAGES` other than ``"as shipped"`` (both in B there).
    """
    t = comparison.time
    win = (t >= start_s) & (t <= stop_s)
    a = np.degrees(comparison.omega_imu_B[stage][win])
    b = np.degrees(comparison.omega_ref_B[stage][win])
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(7.0, 5.6))
    series = [(a[:, k], b[:, k], f"ω_{axis} [°/s]") for k, axis in enumerate("xyz")]
    series.append((np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1), "|ω| [°/s]"))
    for ax, (ia, ob, label) in zip(axes, series, strict=True):
        trace(ax, t[win], ob, color=COLOURS["markers"], lw=1.0, label="optical")
        trace(ax, t[win], ia, color=COLOURS["imu"], lw=0.8, ls="--", label="gyro (R_B_S, lag)")
        ax.set_ylabel(label)
    axes[0].legend(ncol=2, fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time, optical clock [s]")
    fig.suptitle(f"{title} — {stage}")
    return fig


def motion_rigidity(segment, comparison, shade, title: str):
    """Marker cluster deformation and the |ω| error over a recording (05).

    Top: RMS distance of the markers from a rigid fit of their average shape [mm]
    (``segment.fit_rms``); below: |ω| of the gyro minus the optical one, offset removed,
    unfiltered [°/s]. ``shade`` (bool, on ``comparison.time``) is shaded, e.g. the swing phases.
    """
    t = comparison.time
    err = (np.linalg.norm(comparison.omega_imu_B["bias removed"], axis=1)
           - np.linalg.norm(comparison.omega_ref_B["bias removed"], axis=1))
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7.0, 3.8))
    trace(axes[0], segment.time, segment.fit_rms * 1e3, color=COLOURS["markers"], lw=0.8)
    axes[0].set_ylabel("rigid-fit RMS [mm]")
    trace(axes[1], t, np.degrees(err), color=COLOURS["imu"], lw=0.7)
    axes[1].set_ylabel("|ω| gyro − optical [°/s]")
    axes[1].set_xlabel("time, optical clock [s]")
    for ax in axes:
        for start, stop in zip(*true_runs(np.asarray(shade, bool)), strict=True):
            ax.axvspan(t[start], t[stop - 1], color=COLOURS["truth"], alpha=0.15, lw=0)
    fig.suptitle(title)
    return fig
