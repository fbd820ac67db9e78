"""One figure style and one ``save`` for every notebook.

Figures are written as PNG (for reading) and PDF (for papers) with their metadata
stripped, so a rerun on the same pinned environment writes the same bytes. The
output folder is ``figures/`` at the project root, or the folder named by the
environment variable ``IMUBIO_FIGURES`` (the browser test writes elsewhere so that
it never touches the committed figures).
"""

from __future__ import annotations

import io
import os
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from imubio import suite
from imubio.units import STANDARD_GRAVITY

PROJECT_ROOT = suite.current().root

#: rcParams of the suite: a paper-like look, fixed sizes and fonts, no timestamps.
STYLE = {
    "figure.figsize": (7.0, 4.2),
    "figure.dpi": 100,
    "figure.constrained_layout.use": True,
    "savefig.dpi": 150,
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.5,
    "lines.linewidth": 1.1,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "svg.hashsalt": "imubio",
    "pdf.compression": 6,
}

#: Colours used for the two measurement systems in every comparison figure.
COLOURS = {"imu": "#c0392b", "markers": "#1f4e79", "truth": "#7f7f7f"}

_METADATA = {
    "png": {"Software": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
    "svg": {"Creator": None, "Date": None},
}


def apply_style() -> None:
    """Set the suite's rcParams (call once, at the top of a notebook)."""
    plt.rcParams.update(STYLE)


#: The environment variable naming the formats a run writes (``"png"``, ``"png,pdf"``): ``imubio run``
#: sets it from ``--figure-formats`` (PNG by default); unset, as in ``make reproduce``, PNG and PDF.
FORMATS_ENV = "IMUBIO_FIGURE_FORMATS"


def figure_formats(formats: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The formats to write: ``formats``, else ``$IMUBIO_FIGURE_FORMATS``, else PNG and PDF.

    >>> figure_formats(("svg",)), figure_formats()
    (('svg',), ('png', 'pdf'))
    """
    if formats is None:
        text = os.environ.get(FORMATS_ENV, "").strip()
        formats = tuple(f.strip().lower() for f in text.split(",") if f.strip()) or ("png", "pdf")
    bad = [f for f in formats if f not in _METADATA]
    if bad or not formats:
        raise ValueError(f"figure format(s) {', '.join(bad) or '(none)'}: use png, pdf or svg "
                         "(e.g. --figure-formats png,pdf)")
    return tuple(formats)


def figures_folder(folder: str | os.PathLike | None = None) -> Path:
    """The folder figures go to: ``folder``, else ``$IMUBIO_FIGURES``, else the suite's ``figures/``

    (for the installed package's read-only copy, ``figures/`` of the working directory).
    """
    if folder is None:
        folder = os.environ.get("IMUBIO_FIGURES") or suite.current().figures
    return Path(folder)


def save(fig, name: str, folder: str | os.PathLike | None = None,
         formats: tuple[str, ...] | None = None, close: bool = True) -> list[Path]:
    """Write ``fig`` as ``<folder>/<name>.<fmt>`` for each format, byte-identical on rerun.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to write.
    name : str
        File name without extension; names say which paper figure they reproduce
        (``fig3b_sts_natural_1``).
    folder : path, optional
        Output folder (default: see :func:`figures_folder`); created if missing.
    formats : tuple of str, optional
        Any of ``"png"``, ``"pdf"``, ``"svg"`` (default: :func:`figure_formats`).
    close : bool
        Close the figure after writing, so that notebooks print no figure reprs.

    Returns
    -------
    list of Path
        The files written.

    Examples
    --------
    >>> import tempfile, matplotlib.pyplot as plt
    >>> fig, ax = plt.subplots()
    >>> _ = ax.plot([0, 1], [0, 1])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     [p.name for p in save(fig, "demo", folder=tmp)]
    ['demo.png', 'demo.pdf']
    """
    out = figures_folder(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in figure_formats(formats):
        path = out / f"{name}.{fmt}"
        # laid out once by the style's constrained layout: bbox_inches="tight" would draw it twice
        fig.savefig(path, format=fmt, metadata=_METADATA[fmt])
        written.append(path)
    if close:
        plt.close(fig)
    return written


def show(fig, name: str, folder: str | os.PathLike | None = None,
         formats: tuple[str, ...] | None = None) -> None:
    """Save ``fig`` like :func:`save`, display it once in the notebook, then close it.

    Outside a notebook this is :func:`save`. Returns nothing, so that a notebook cell
    ending in ``show(...)`` prints no file paths (they differ between checkouts).

    The notebook shows the PNG just written (at ``savefig.dpi``, drawn at the figure's own
    size on the page), so a figure is drawn once, not again by the inline backend.
    """
    written = save(fig, name, folder=folder, formats=formats, close=False)
    try:
        from IPython import get_ipython
        from IPython.display import Image, display
    except ImportError:  # pragma: no cover - IPython ships with the pinned environment
        get_ipython = None
    if get_ipython is not None and get_ipython() is not None:
        display(_display_image(fig, written, Image))
    plt.close(fig)


def _display_image(fig, written: list[Path], image_type):
    """The PNG a notebook shows: the one written, else one drawn now (a run writing PDF or SVG only)."""
    png = next((p.read_bytes() for p in written if p.suffix == ".png"), None)
    if png is None:
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", metadata=_METADATA["png"])
        png = buffer.getvalue()
    return image_type(data=png, format="png", width=round(fig.get_figwidth() * fig.dpi))


def decimated(x: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray:
    """Indices of the samples of a line (x, y) that draw it as all of them do, at ``columns``
    bins across its x range: each bin's first, last, lowest and highest sample (M4; Jugel et
    al. 2014, "M4: a visualization-oriented time series data aggregation"), and every
    non-finite sample with its neighbours, so a gap in the line stays where it was.

    For drawing only: metrics are never computed on decimated data. With ``columns`` several
    times the axes' width in pixels, no pixel column loses its extremes or its end points.

    Parameters
    ----------
    x : ndarray, shape (N,) — increasing (e.g. time [s])
    y : ndarray, shape (N,) — the values drawn
    columns : int — bins across x (a line of at most 4 samples a bin is returned whole)

    Returns
    -------
    ndarray of int, shape (M,) — increasing indices into x and y, M ≤ N

    Examples
    --------
    >>> t = np.linspace(0, 1, 100_001)
    >>> keep = decimated(t, np.sin(40 * t), columns=1000)
    >>> len(keep) <= 4000, int(keep[0]), int(keep[-1])
    (True, 0, 100000)
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    if n <= 4 * columns or columns < 1:
        return np.arange(n)
    bins = np.minimum(((x - x[0]) / (x[-1] - x[0]) * columns).astype(np.int64), columns - 1)
    starts = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])
    stops = np.r_[starts[1:], n]
    finite = np.isfinite(y)
    filled = np.where(finite, y, np.nan)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a bin of NaN only: no extreme
        low = np.fmin.reduceat(filled, starts)
        high = np.fmax.reduceat(filled, starts)
    of_bin = np.repeat(np.arange(len(starts)), stops - starts)
    at_low = np.flatnonzero(filled == low[of_bin])
    at_high = np.flatnonzero(filled == high[of_bin])
    first_low = at_low[np.r_[True, of_bin[at_low][1:] != of_bin[at_low][:-1]]]
    first_high = at_high[np.r_[True, of_bin[at_high][1:] != of_bin[at_high][:-1]]]
    gaps = np.flatnonzero(~finite)
    keep = np.concatenate([starts, stops - 1, first_low, first_high, gaps,
                           np.clip(gaps - 1, 0, n - 1), np.clip(gaps + 1, 0, n - 1)])
    return np.unique(keep)


def _trace(ax, x, y, *args, **kwargs):
    """``ax.plot(x, y, …)`` of a long trace, decimated for drawing (:func:`decimated`) at four
    bins a pixel column of the figure's width as saved."""
    fig = ax.get_figure()
    dpi = plt.rcParams["savefig.dpi"]
    columns = 4 * int(np.ceil(fig.get_figwidth() * (fig.dpi if dpi == "figure" else dpi)))
    keep = decimated(x, y, columns)
    return ax.plot(np.asarray(x)[keep], np.asarray(y)[keep], *args, **kwargs)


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
            _trace(ax, t, raw[:, k], lw=0.8, label=axis)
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
            _trace(row[0], mk.time, mk.q_G_B[:, k], lw=0.9, label=comp)
        for k, axis in enumerate("xyz"):
            _trace(row[1], mk.time, np.degrees(mk.omega_B[:, k]), lw=0.9, label=axis)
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
        _trace(axes[0], time, np.degrees(omega_increment_B[:, k]), lw=0.9, label=f"{axis}_B")
        _trace(axes[1], time, np.degrees(omega_derivative_B[:, k] - omega_increment_B[:, k]), lw=0.9,
               label=f"{axis}_B")
    axes[0].set_ylabel("ω_B [°/s]")
    axes[1].set_ylabel("2 q*⊗q̇ − increment [°/s]")
    axes[1].set_xlabel("time [s]")
    axes[0].legend(ncol=3, fontsize=7)
    fig.suptitle(f"Marker ω_B by two formulas — {name}")
    return fig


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
        _trace(ax, c.time, imu[:, k] * scale, color=COLOURS["imu"], label="inertial sensor")
        if guard.any():
            _trace(ax, c.time, in_guard[:, k] * scale, color=COLOURS["imu"], lw=0.7, alpha=0.5)
        _trace(ax, c.time, mark[:, k] * scale, "--", color=COLOURS["markers"], label="markers")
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


# =========================================================================================
# 07 · The paper's outlook: orientation and position from the IMU alone
# (appended section; the functions above are untouched)
# =========================================================================================
def _shade_saturated(ax, time, saturated):
    if np.any(saturated):
        ax.fill_between(time, 0, 1, where=saturated, transform=ax.get_xaxis_transform(),
                        color="#f6d7a7", lw=0, label="gyro saturated")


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
    _trace(ax, t.time, t.inclination_imu_deg, color=COLOURS["imu"], label="IMU alone (VQF, 6-D)")
    _trace(ax, t.time, t.inclination_markers_deg, "--", color=COLOURS["markers"], label="markers")
    _shade_saturated(ax, t.time, t.saturated)
    ax.set_ylabel("inclination from vertical [°]")
    ax.legend(ncol=3, fontsize=7, loc="upper right")
    err = np.where(t.used, t.inclination_imu_deg - t.inclination_markers_deg, np.nan)
    _trace(ax_err, t.time, err, color="k", lw=0.8)
    _shade_saturated(ax_err, t.time, t.saturated)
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
        _shade_saturated(ax, t.time[t.strapdown.window], t.saturated[t.strapdown.window])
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


# ------------------------------------------------------------- 05 real recordings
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
        _trace(ax, t[win], ob, color=COLOURS["markers"], lw=1.0, label="optical")
        _trace(ax, t[win], ia, color=COLOURS["imu"], lw=0.8, ls="--", label="gyro (R_B_S, lag)")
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
    _trace(axes[0], segment.time, segment.fit_rms * 1e3, color=COLOURS["markers"], lw=0.8)
    axes[0].set_ylabel("rigid-fit RMS [mm]")
    _trace(axes[1], t, np.degrees(err), color=COLOURS["imu"], lw=0.7)
    axes[1].set_ylabel("|ω| gyro − optical [°/s]")
    axes[1].set_xlabel("time, optical clock [s]")
    for ax in axes:
        for start, stop in zip(*_runs(np.asarray(shade, bool)), strict=True):
            ax.axvspan(t[start], t[stop - 1], color=COLOURS["truth"], alpha=0.15, lw=0)
    fig.suptitle(title)
    return fig


def _runs(mask):
    from imubio.signals import true_runs

    return true_runs(mask)


# =========================================================================================
# 06 · Cohorts: many subjects' results side by side (appended section)
# =========================================================================================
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
    _trace(ax, t.time, t.angles_imu[:, 0], color=COLOURS["imu"], label="IMUs (VQF, 6-D)")
    _trace(ax, t.time, t.angles_markers[:, 0], "--", color=COLOURS["markers"], label="markers")
    ax.set_ylabel(f"{t.joint} {t.angle_names[0]} [°]")
    ax.legend(fontsize=7, loc="upper right")
    for k, style in zip(range(3), ("-", "--", ":"), strict=True):
        err = np.where(t.used, t.angles_imu[:, k] - t.angles_markers[:, k], np.nan)
        _trace(ax_err, t.time, err, color="k", ls=style, lw=0.8, label=t.angle_names[k].replace("_", " "))
    _shade_saturated(ax, t.time, t.saturated)
    _shade_saturated(ax_err, t.time, t.saturated)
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
