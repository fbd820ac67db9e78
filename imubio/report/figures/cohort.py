"""Many subjects' results side by side (06): Bland–Altman of peak ω, calibration and agreement
per subject."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from imubio.report.figures.style import COLOURS

__all__ = ['cohort_bland_altman', 'cohort_calibration', 'cohort_agreement']


def cohort_bland_altman(table, limits):
    """Bland–Altman of peak |ω_B|, gyro against markers, one point an unsaturated trial, by subject (06).

    Parameters
    ----------
    table : pandas.DataFrame — the cohort table (``imubio.run.cohort``), one row per subject and trial
    limits : pandas.Series — ``imubio.run.cohort.bland_altman_peaks(table)`` (bias and 95 % limits [°/s])

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    table = table[table["saturated_samples"].fillna(0) == 0]  # a clipped gyro did not measure its peak
    for subject, rows in table.groupby("subject", sort=False):
        imu, mark = rows["omega_B_peak_imu_deg_s"], rows["omega_B_peak_markers_deg_s"]
        ax.plot((imu + mark) / 2, imu - mark, "o", ms=4, label=subject)
    for key, style in (("bias [°/s]", "-"), ("lower 95 % [°/s]", "--"), ("upper 95 % [°/s]", "--")):
        ax.axhline(limits[key], color=COLOURS["truth"], ls=style, lw=0.9)
        ax.annotate(f"{key.split(' [')[0]}: {limits[key]:.3g}", (1.0, limits[key]), xycoords=("axes fraction", "data"),
                    ha="right", va="bottom", fontsize=7)
    ax.set_xlabel("mean of gyro and markers, peak |ω_B| [°/s]")
    ax.set_ylabel("gyro − markers [°/s]")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    fig.suptitle("Peak thigh angular velocity: gyro against markers across the cohort")
    return fig


def cohort_calibration(per_subject):
    """Per subject: the R_B_S error (or its predicted 1σ) and both sensors' delays (06).

    ``per_subject`` is ``imubio.run.cohort.per_subject(table)``; with ground truth the actual
    R_B_S error and gyro delay error are drawn, else the delays alone.
    """
    has_truth = "R_B_S_error_deg" in per_subject
    n = 3 if has_truth else 1
    fig, axes = plt.subplots(1, n, figsize=(2.4 * n + 0.6, 3.0), squeeze=False)
    axes = axes[0]
    x = np.arange(len(per_subject))
    axes[0].plot(x, per_subject["delay_gyro_s"] * 1e3, "o", color=COLOURS["imu"], label="gyro")
    axes[0].plot(x, per_subject["delay_accel_s"] * 1e3, "s", color=COLOURS["markers"], label="accelerometer")
    axes[0].set_ylabel("delay behind the markers [ms]")
    axes[0].legend(fontsize=7)
    if has_truth:
        axes[1].plot(x, per_subject["R_B_S_error_deg"], "o", color=COLOURS["markers"])
        axes[1].set_ylabel("R_B_S error [°]")
        axes[2].plot(x, per_subject["delay_gyro_error_ms"], "o", color=COLOURS["imu"])
        axes[2].axhline(0, color=COLOURS["truth"], lw=0.8)
        axes[2].set_ylabel("gyro delay error [ms]")
    for ax in axes:
        ax.set_xticks(x, [s.replace("subject_", "") for s in per_subject.index], fontsize=7)
        ax.set_xlabel("subject")
    fig.suptitle("Calibration across subjects")
    return fig


def cohort_agreement(table, outliers=None):
    """Per-trial RMSE of ω_B [°/s] and COM specific force [m/s²] by subject; outliers ringed (06)."""
    fig, axes = plt.subplots(1, 2, figsize=(7.0, 3.0))
    subjects = list(dict.fromkeys(table["subject"]))
    pos = {s: i for i, s in enumerate(subjects)}
    for ax, col, label in ((axes[0], "omega_B_rmse_deg_s", "ω_B RMSE [°/s]"),
                           (axes[1], "f_com_B_rmse_m_s2", "COM force RMSE [m/s²]")):
        ax.plot([pos[s] for s in table["subject"]], table[col], "o", ms=4, color=COLOURS["imu"])
        if outliers is not None and len(outliers):
            hit = outliers[outliers["figure"] == col]
            ax.plot([pos[s] for s in hit["subject"]], hit["value"], "o", ms=10, mfc="none",
                    color="black", label="outlier")
            if len(hit):
                ax.legend(fontsize=7)
        ax.set_xticks(range(len(subjects)), [s.replace("subject_", "") for s in subjects], fontsize=7)
        ax.set_xlabel("subject")
        ax.set_ylabel(label)
    fig.suptitle("Gyro and accelerometer against the markers, every trial of every subject")
    return fig
