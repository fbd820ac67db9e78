"""The sensor unit's figures: the characterisation set with its rests and turns, each sensor's
Allan deviation (01), and gravity in the segment frame per static pose (02)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from imubio.report.figures.style import COLOURS
from imubio.report.figures.traces import trace
from imubio.units import STANDARD_GRAVITY

__all__ = ['characterisation_recording', 'allan_deviation', 'five_pose_gravity']


def characterisation_recording(imu, sensor_cal, units: str = "V"):
    """The static characterisation set (01): raw outputs with the rests and turns found.

    Parameters
    ----------
    imu : imubio.study.recordings.ImuSignals
        The characterisation recording (its time and raw channels).
    sensor_cal : imubio.characterisation.SensorCalibration
        Its ``rests`` and ``turns`` (sample slices) are shaded grey and orange.
    units : str
        The study's ``imu.units``: ``"V"`` labels the channels in volts; anything else in SI
        (``recordings.load_imu`` converts g and °/s to SI).
    """
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7.0, 4.6))
    t = imu.time
    for ax, raw, what in ((axes[0], imu.accel_raw, "accelerometer"), (axes[1], imu.gyro_raw, "gyroscope")):
        for k, axis in enumerate("xyz"):
            trace(ax, t, raw[:, k], lw=0.8, label=axis)
        for r in sensor_cal.rests:
            ax.axvspan(t[r.start], t[min(r.stop, len(t)) - 1], color="0.85", lw=0)
        for r in sensor_cal.turns:
            ax.axvspan(t[r.start], t[min(r.stop, len(t)) - 1], color="#f6d7a7", lw=0)
        unit = units if units in ("V", "counts") else ("m/s²" if what == "accelerometer" else "rad/s")
        ax.set_ylabel(f"{what} output [{unit}]")
    axes[0].legend(ncol=3, loc="upper right")
    axes[1].set_xlabel("time [s]")
    axes[0].set_title("Static characterisation set: rests (grey) and turns (orange)")
    return fig


def allan_deviation(channels, kind: str):
    """Allan deviation of one sensor's three channels (01), with the datasheet density and
    the fitted noise terms.

    Parameters
    ----------
    channels : list of imubio.characterisation.noise.ChannelNoise
        From ``unit.characterise_noise``; those of ``kind`` are drawn.
    kind : str
        ``"accel"`` (drawn in µg) or ``"gyro"`` (in °/s).

    Each channel: its overlapping Allan deviation with the confidence band, and the fitted
    −½ line (white noise: N/√τ), the flat level 0.664·B and the +½ line (rate random walk) as
    thin lines; the datasheet density as a dashed −½ line (σ = density/√(2τ)); the bandwidth
    limit of the fit shaded.
    """
    # here, not at the top: allantools and scipy.stats (~1.6 s) only for notebook 01's figure
    from imubio.characterisation.noise import FLICKER_FACTOR

    scale, unit = (1e6 / STANDARD_GRAVITY, "µg") if kind == "accel" else (np.degrees(1.0), "°/s")
    sel = [c for c in channels if c.kind == kind]
    if not sel:
        raise ValueError(f"no {kind!r} channels to draw; channels have kinds "
                         f"{sorted({c.kind for c in channels})}")
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for k, c in enumerate(sel):
        col = f"C{k}"
        t, p = c.curve.tau, c.params
        ax.fill_between(t, c.curve.low * scale, c.curve.high * scale, color=col, alpha=0.2, lw=0)
        ax.loglog(t, c.curve.adev * scale, color=col, lw=1.2, label=f"{c.channel}: white "
                  f"{p.density_one_sided * scale:.3g} {unit}/√Hz, B {p.bias_instability * scale:.3g} {unit}")
        ax.loglog(t, p.white / np.sqrt(t) * scale, color=col, lw=0.6, ls=":")
        ax.axhline(p.bias_instability * FLICKER_FACTOR * scale, color=col, lw=0.6, ls=":")
        if np.isfinite(p.rate_random_walk):
            ax.loglog(t, p.rate_random_walk * np.sqrt(t / 3) * scale, color=col, lw=0.6, ls=":")
    t = sel[0].curve.tau
    ax.loglog(t, sel[0].datasheet_density / np.sqrt(2 * t) * scale, color="k", lw=1.0, ls="--",
              label=f"datasheet density {sel[0].datasheet_density * scale:.3g} {unit}/√Hz")
    ax.axvspan(t[0], sel[0].params.fit_range_s[0], color="0.9", lw=0)
    top = max(float(np.max(c.curve.high)) for c in sel) * scale
    bottom = min(float(np.min(c.curve.low[c.curve.low > 0])) for c in sel) * scale
    ax.set_ylim(bottom / 2, top * 2)
    ax.set_xlabel("averaging time τ [s]")
    ax.set_ylabel(f"Allan deviation [{unit}]")
    name = "accelerometer" if kind == "accel" else "gyroscope"
    ax.set_title(f"{name}: overlapping Allan deviation ({c.curve.ci:.1%} band; grey: below the bandwidth limit)",
                 fontsize=8)
    ax.legend(fontsize=6.5, loc="lower left")
    ax.grid(True, which="both", lw=0.3)
    return fig


def five_pose_gravity(segment_cal):
    """Gravity in the segment frame per static pose (02): markers against the IMU by R_B_S.

    Two projections of the unit sphere (x–y and z–y of B): the up direction from the
    markers, and the calibrated specific force rotated by the fitted R_B_S.
    """
    fit = segment_cal.fit
    up_from_imu = segment_cal.f_S @ fit.R_B_S.T
    up_from_imu /= np.linalg.norm(up_from_imu, axis=1, keepdims=True)
    fig, axes = plt.subplots(1, 2, figsize=(7.0, 3.2))
    for (i, j), ax in zip(((0, 1), (2, 1)), axes, strict=True):
        ax.add_patch(plt.Circle((0, 0), 1, fill=False, color="0.7", lw=0.6))
        ax.plot(segment_cal.up_B[:, i], segment_cal.up_B[:, j], "o", color=COLOURS["markers"],
                label="markers: up in B")
        ax.plot(up_from_imu[:, i], up_from_imu[:, j], "x", color=COLOURS["imu"],
                label="IMU: R_B_S · f_S / |f_S|")
        for k, name in enumerate(segment_cal.poses.index):
            ax.annotate(name, (segment_cal.up_B[k, i], segment_cal.up_B[k, j]), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
        ax.set_xlabel(f"{'xyz'[i]}_B")
        ax.set_ylabel(f"{'xyz'[j]}_B")
        ax.set_aspect("equal")
        ax.set_xlim(-1.1, 1.1)
        ax.set_ylim(-1.1, 1.1)
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle("Gravity in the segment frame per static pose (eq. 1–5 fit)")
    return fig
