"""The paper's outlook (07): orientation and position from the IMU alone against the markers, and
BROAD's error measures."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from imubio.report.figures.style import COLOURS
from imubio.report.figures.traces import shade_saturated, trace

__all__ = ['outlook_inclination', 'outlook_com', 'broad_errors']


def outlook_inclination(trial, segment_name: str = "segment"):
    """Thigh sagittal inclination from the IMU alone against the markers, and their difference.

    Parameters
    ----------
    trial : imubio.chains.orientation.OutlookTrial
    segment_name : str
        For the title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = trial
    fig, (ax, ax_err) = plt.subplots(2, 1, sharex=True, figsize=(6.0, 4.2),
                                     gridspec_kw={"height_ratios": [2, 1]})
    trace(ax, t.time, t.inclination_imu_deg, color=COLOURS["imu"], label="IMU alone (VQF, 6-D)")
    trace(ax, t.time, t.inclination_markers_deg, "--", color=COLOURS["markers"], label="markers")
    shade_saturated(ax, t.time, t.saturated)
    ax.set_ylabel("inclination from vertical [°]")
    ax.legend(ncol=3, fontsize=7, loc="upper right")
    err = np.where(t.used, t.inclination_imu_deg - t.inclination_markers_deg, np.nan)
    trace(ax_err, t.time, err, color="k", lw=0.8)
    shade_saturated(ax_err, t.time, t.saturated)
    ax_err.set_ylabel("IMU − markers [°]")
    ax_err.set_xlabel("time (optical clock) [s]")
    fig.suptitle(f"Sagittal inclination of the {segment_name} — {t.name}")
    return fig


def _along(p, direction):
    """Displacement in cm: vertical (direction None) or along a horizontal unit vector."""
    return 100 * (p[:, 2] if direction is None else p[:, :2] @ direction)


def outlook_com(trial, plain=None, segment_name: str = "segment"):
    """COM displacement over the rise by strapdown integration against the markers' COM.

    Two panels: vertical rise, and horizontal displacement along the direction the
    markers' COM moved (the IMU's heading turned onto the markers').

    Parameters
    ----------
    trial : imubio.chains.orientation.OutlookTrial
        With the rests' gravity (the default).
    plain : imubio.chains.orientation.OutlookTrial, optional
        The same trial with constant gravity, drawn dotted.
    segment_name : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = trial
    time = t.com_time
    mk = t.com_markers_L
    end = mk[np.isfinite(mk).all(axis=1)][-1, :2]
    fwd = end / np.linalg.norm(end) if np.linalg.norm(end) > 0 else np.array([1.0, 0.0])
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6.0, 4.2))
    for ax, k, label in ((axes[0], None, "vertical rise [cm]"), (axes[1], fwd, "forward [cm]")):
        ax.plot(time, _along(t.com_imu_L, k), color=COLOURS["imu"], label="IMU strapdown, gravity from the rests")
        if plain is not None:
            ax.plot(plain.com_time, _along(plain.com_imu_L, k), ":", color=COLOURS["imu"],
                    label="IMU strapdown, constant g")
        ax.plot(time, _along(mk, k), "--", color=COLOURS["markers"], label="markers")
        shade_saturated(ax, t.time[t.strapdown.window], t.saturated[t.strapdown.window])
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("time (optical clock) [s]")
    fig.suptitle(f"COM of the {segment_name} over the rise — {t.name}")
    return fig


def broad_errors(trial, estimates: dict):
    """BROAD's total, heading and inclination error over time (RMS over 1 s), one line per filter.

    Parameters
    ----------
    trial : imubio.chains.orientation.BroadTrial
    estimates : dict of str → ndarray, shape (N, 4)
        Orientation estimates keyed by label (``orientation.broad_estimates``); labels
        with ``6-D`` are drawn after removing their constant heading offset.

    Returns
    -------
    matplotlib.figure.Figure
    """
    # here, not at the top: the orientation chain (~0.85 s) only for notebook 07's BROAD figure
    from imubio.chains import orientation

    colours = ["#c0392b", "#e67e22", "#1f4e79", "#5dade2"]
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(6.0, 5.0))
    time = trial.time
    for (label, q), colour in zip(estimates.items(), colours, strict=True):
        if "6-D" in label:
            q = orientation.remove_heading_offset(q, orientation.heading_offset(q, trial.q_ref, trial.movement))
        e = orientation.error_angles(q, trial.q_ref)
        for ax, key in zip(axes, ("total", "heading", "inclination"), strict=True):
            err = np.degrees(np.where(trial.movement, e[key], np.nan))
            # RMS over 1 s windows, one point every 0.25 s: the error's course without the
            # movement's own oscillation, which would fill the page (and the files)
            w, step = int(round(trial.rate)), int(round(trial.rate / 4))
            starts = np.arange(0, len(err) - w + 1, step)
            rms = np.array([np.sqrt(np.mean(err[i:i + w] ** 2)) for i in starts])
            ax.plot(time[starts + w // 2], rms, color=colour, lw=1.0, label=label)
    for ax, key in zip(axes, ("total", "heading", "inclination"), strict=True):
        ax.set_ylabel(f"{key} error,\n1 s RMS [°]")
    axes[0].legend(ncol=2, fontsize=7, loc="upper left")
    axes[-1].set_xlabel("time from the excerpt's start [s]")
    fig.suptitle(f"BROAD {trial.name}: orientation error against the optical reference")
    return fig
