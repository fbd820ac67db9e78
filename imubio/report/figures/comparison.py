"""The IMU against the markers, trial by trial (04): the paper's Fig. 3 and every trial at a glance."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from imubio.report.figures.style import COLOURS, save, show
from imubio.report.figures.traces import trace

__all__ = ['fig3', 'fig3_all', 'trials_overview']


def fig3(comparison, quantity: str, segment_name: str = "segment"):
    """The paper's Fig. 3 for one trial: (a) COM specific force or (b) angular velocity.

    Three panels (x, y, z of the segment frame B), the inertial sensor solid and the
    markers dashed; samples where a sensor sat at its rail are shaded and the sensor's
    line is broken there; the guard band either side, left out of the metrics (the
    filter smears the clip into it), is shaded in a lighter tone and its line drawn faint.

    Parameters
    ----------
    comparison : imubio.chains.pipeline.TrialComparison
        One trial, IMU and markers on common times.
    quantity : {"a", "b"}
        ``"a"``: specific force at the COM [m/s²]; ``"b"``: angular velocity [°/s].
    segment_name : str
        For the title (the study's ``segment.name``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    c = comparison
    if quantity == "a":
        imu, mark, unit, scale, label = c.f_imu_B, c.f_markers_B, "m/s²", 1.0, "specific force at the COM"
    elif quantity == "b":
        imu, mark, unit, scale, label = (c.omega_imu_B, c.omega_markers_B, "°/s", np.degrees(1.0),
                                         "angular velocity")
    else:
        raise ValueError(f"quantity is {quantity!r}; use 'a' (specific force) or 'b' (angular velocity)")
    # A saturated sample was not measured: break the sensor's line there (it was bridged
    # only so the filter would not smear the clip), and shade the guard band left out of
    # the metrics in a lighter tone than the saturated samples themselves.
    guard = c.excluded & ~c.saturated
    in_guard = np.where(guard[:, None], imu, np.nan)  # measured, but smeared by the filter
    imu = np.where(c.excluded[:, None], np.nan, imu)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(6.0, 5.0))
    for k, ax in enumerate(axes):
        trace(ax, c.time, imu[:, k] * scale, color=COLOURS["imu"], label="inertial sensor")
        if guard.any():
            trace(ax, c.time, in_guard[:, k] * scale, color=COLOURS["imu"], lw=0.7, alpha=0.5)
        trace(ax, c.time, mark[:, k] * scale, "--", color=COLOURS["markers"], label="markers")
        if c.saturated.any():
            ax.fill_between(c.time, 0, 1, where=c.saturated, transform=ax.get_xaxis_transform(),
                            color="#f0b060", lw=0, label="sensor saturated")
            ax.fill_between(c.time, 0, 1, where=guard, transform=ax.get_xaxis_transform(),
                            color="#fbe8cc", lw=0, label="guard band (not in the metrics)")
        ax.set_ylabel(f"{'xyz'[k]}_B [{unit}]")
    axes[0].legend(ncol=2, fontsize=7, loc="upper left")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Fig. 3{quantity}: {label} of the {segment_name} — {c.name}")
    return fig


def fig3_all(result, show_trials=(), every_trial: bool = True) -> list[str]:
    """Fig. 3a and 3b of a ``pipeline.StudyResult``'s trials to files; show some.

    The trials in ``show_trials`` are written (``fig3a_<trial>``, ``fig3b_<trial>``) and
    displayed; with ``every_trial`` every other trial's pair is written too, not shown, so
    a study with many trials keeps a short notebook (writing figures is what a many-trial
    run spends its time on: leave ``every_trial`` off to keep it fast). Returns the figure
    names written.
    """
    names = []
    segment = result.study.segment.name
    for trial, comparison in result.comparisons.items():
        if not (every_trial or trial in show_trials):
            continue
        for quantity in "ab":
            name = f"fig3{quantity}_{trial}"
            fig = fig3(comparison, quantity, segment)
            (show if trial in show_trials else save)(fig, name)
            names.append(name)
    return names


def trials_overview(result):
    """Every trial of a study in one figure: the gyro's ω_B RMSE against the optical one, and
    each system's peak |ω_B| (the headline figures, :data:`imubio.contract.TRIAL_KEYS`); the
    featured trials (those a report draws in full) named, saturated trials marked.

    One figure whatever the number of trials, so a run of many trials draws its per-trial
    figures for the featured trials only and this one for all.

    Parameters
    ----------
    result : imubio.contract.ChainResult — either chain's result

    Returns
    -------
    matplotlib.figure.Figure
    """
    figures = result.trial_figures()
    names = result.trial_names
    featured = set(result.featured_trials())
    x = np.arange(len(names))
    rmse = np.array([figures[n]["omega_B_rmse_deg_s"] for n in names], float)
    peak_imu = np.array([figures[n]["omega_B_peak_imu_deg_s"] for n in names], float)
    peak_ref = np.array([figures[n]["omega_B_peak_markers_deg_s"] for n in names], float)
    clipped = np.array([(figures[n]["saturated_samples"] or 0) > 0 for n in names])
    fig, axes = plt.subplots(1, 2, figsize=(7.0, 3.2))
    axes[0].plot(x, rmse, "o", ms=3.5, color=COLOURS["imu"], label="trial")
    axes[0].plot(x[clipped], rmse[clipped], "s", ms=7, mfc="none", color="#e67e22", label="gyro saturated")
    axes[0].xaxis.set_major_locator(plt.MaxNLocator(integer=True))
    axes[0].set_xlabel("trial (study order)")
    axes[0].set_ylabel("ω_B RMSE, gyro − optical [°/s]")
    axes[1].plot(peak_ref, peak_imu, "o", ms=3.5, color=COLOURS["markers"])
    axes[1].plot(peak_ref[clipped], peak_imu[clipped], "s", ms=7, mfc="none", color="#e67e22")
    span = [np.nanmin([peak_ref, peak_imu]), np.nanmax([peak_ref, peak_imu])]
    axes[1].plot(span, span, color=COLOURS["truth"], lw=0.8, label="equal")
    axes[1].set_xlabel("peak |ω_B|, optical [°/s]")
    axes[1].set_ylabel("peak |ω_B|, gyro [°/s]")
    for k, name in enumerate(names):
        if name in featured:
            axes[0].annotate(name, (x[k], rmse[k]), xytext=(3, 3), textcoords="offset points", fontsize=6.5)
            axes[1].annotate(name, (peak_ref[k], peak_imu[k]), xytext=(3, -8), textcoords="offset points",
                             fontsize=6.5)
    handles = axes[0].lines[:2] + axes[1].lines[2:]
    fig.legend(handles, [h.get_label() for h in handles], fontsize=7, ncol=3, loc="outside lower center")
    fig.suptitle(f"All {len(names)} trials: gyro against the optical system (named: the trials drawn in full)")
    return fig
