"""A joint from two sensors (09): the JCS angles against the markers, and Bland–Altman of peak flexion."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from imubio.report.figures.style import COLOURS
from imubio.report.figures.traces import shade_saturated, trace

__all__ = ['knee_angles', 'peak_flexion_bland_altman']


def knee_angles(trial):
    """The knee's three JCS angles from the IMUs against the markers over one trial, and their
    difference (imubio.chains.joint_imu).

    Parameters
    ----------
    trial : imubio.chains.joint_imu.JointTrial — its ``saturated`` samples (an IMU at a rail) shaded

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = trial
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6.0, 4.6), gridspec_kw={"height_ratios": [2, 1]})
    ax, ax_err = axes
    trace(ax, t.time, t.angles_imu[:, 0], color=COLOURS["imu"], label="IMUs (VQF, 6-D)")
    trace(ax, t.time, t.angles_markers[:, 0], "--", color=COLOURS["markers"], label="markers")
    ax.set_ylabel(f"{t.joint} {t.angle_names[0]} [°]")
    ax.legend(fontsize=7, loc="upper right")
    for k, style in zip(range(3), ("-", "--", ":"), strict=True):
        err = np.where(t.used, t.angles_imu[:, k] - t.angles_markers[:, k], np.nan)
        trace(ax_err, t.time, err, color="k", ls=style, lw=0.8, label=t.angle_names[k].replace("_", " "))
    shade_saturated(ax, t.time, t.saturated)
    shade_saturated(ax_err, t.time, t.saturated)
    ax_err.set_ylabel("IMUs − markers [°]")
    ax_err.set_xlabel("time (optical clock) [s]")
    ax_err.legend(fontsize=6, ncol=3, loc="upper left")
    fig.suptitle(f"{t.side.capitalize()} {t.joint}, JCS angles — {t.name} (headings: {t.heading.replace('_', ' ')})")
    return fig


def peak_flexion_bland_altman(table, agreement):
    """Bland–Altman of the peak flexion across trials, IMUs against markers (imubio.chains.joint_imu).

    Parameters
    ----------
    table : pandas.DataFrame — ``joint_imu.joint_table``, one row a trial
    agreement : dict — ``joint_imu.peak_flexion_agreement`` (bias and 95 % limits [°])

    Returns
    -------
    matplotlib.figure.Figure
    """
    imu, mark = table["peak_flexion_imu_deg"], table["peak_flexion_markers_deg"]
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    ax.plot((imu + mark) / 2, imu - mark, "o", ms=5, color=COLOURS["imu"])
    for name, x, y in zip(table.index, (imu + mark) / 2, imu - mark, strict=True):
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    for key, style in (("bias_deg", "-"), ("lower_deg", "--"), ("upper_deg", "--")):
        ax.axhline(agreement[key], color=COLOURS["truth"], ls=style, lw=0.9)
        ax.annotate(f"{key.split('_')[0]}: {agreement[key]:.3g}°", (1.0, agreement[key]),
                    xycoords=("axes fraction", "data"), ha="right", va="bottom", fontsize=7)
    ax.set_xlabel("mean of IMUs and markers, peak flexion [°]")
    ax.set_ylabel("IMUs − markers [°]")
    fig.suptitle(f"Peak knee flexion: IMUs against markers, {agreement['n_trials']} trials")
    return fig
