"""The markers' reference angular velocity (03): residual analysis, orientation and ω_B per trial,
and the two formulas for ω_B side by side."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from imubio.report.figures.traces import trace

__all__ = ['residual_analysis', 'marker_omega', 'omega_methods']


def residual_analysis(residuals, cutoff_hz: float):
    """Winter's residual analysis (03): residual rms against cut-off, per trial [mm]."""
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    many = len(residuals.columns) > 8  # a legend of every trial would not fit: thin lines, one entry
    for k, name in enumerate(residuals.columns):
        if many:
            ax.plot(residuals.index, residuals[name], lw=0.5, color="0.45", alpha=0.6,
                    label=f"{len(residuals.columns)} trials" if k == 0 else None)
        else:
            ax.plot(residuals.index, residuals[name], lw=0.9, label=name)
    ax.axvline(cutoff_hz, color="k", ls="--", lw=0.8, label=f"cut-off {cutoff_hz:.2f} Hz")
    ax.set_xlabel("cut-off frequency [Hz]")
    ax.set_ylabel("residual rms [mm]")
    ax.set_title("Residual analysis of the cluster marker coordinates (Winter)")
    ax.legend(fontsize=7)
    return fig


def marker_omega(marker_trials: dict):
    """Segment orientation (quaternions) and ω_B from the markers (03), one row a trial."""
    n = len(marker_trials)
    fig, axes = plt.subplots(n, 2, figsize=(7.0, 1.9 * n), sharex="row", squeeze=False)
    for row, (name, mk) in zip(axes, marker_trials.items(), strict=True):
        for k, comp in enumerate("wxyz"):
            trace(row[0], mk.time, mk.q_G_B[:, k], lw=0.9, label=comp)
        for k, axis in enumerate("xyz"):
            trace(row[1], mk.time, np.degrees(mk.omega_B[:, k]), lw=0.9, label=axis)
        row[0].set_ylabel(f"{name}\nq_G_B")
        row[1].set_ylabel("ω_B [°/s]")
    axes[0, 0].legend(ncol=4, fontsize=7)
    axes[0, 1].legend(ncol=3, fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    axes[-1, 1].set_xlabel("time [s]")
    fig.suptitle("Segment orientation (quaternions) and angular velocity from the markers")
    return fig


def omega_methods(time, omega_increment_B, omega_derivative_B, name: str):
    """ω_B by the increment method against the paper's 2 q* ⊗ q̇ (03): both, and their difference [°/s]."""
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6.5, 3.8))
    for k, axis in enumerate("xyz"):
        trace(axes[0], time, np.degrees(omega_increment_B[:, k]), lw=0.9, label=f"{axis}_B")
        trace(axes[1], time, np.degrees(omega_derivative_B[:, k] - omega_increment_B[:, k]), lw=0.9,
               label=f"{axis}_B")
    axes[0].set_ylabel("ω_B [°/s]")
    axes[1].set_ylabel("2 q*⊗q̇ − increment [°/s]")
    axes[1].set_xlabel("time [s]")
    axes[0].legend(ncol=3, fontsize=7)
    fig.suptitle(f"Marker ω_B by two formulas — {name}")
    return fig
