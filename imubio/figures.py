"""One figure style and one ``save`` for every notebook.

Figures are written as PNG (for reading) and PDF (for papers) with their metadata
stripped, so a rerun on the same pinned environment writes the same bytes. The
output folder is ``figures/`` at the project root, or the folder named by the
environment variable ``IMUBIO_FIGURES`` (the browser test writes elsewhere so that
it never touches the committed figures).
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]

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


def figures_folder(folder: str | os.PathLike | None = None) -> Path:
    """The folder figures go to: ``folder``, else ``$IMUBIO_FIGURES``, else ``figures/``."""
    if folder is None:
        folder = os.environ.get("IMUBIO_FIGURES") or PROJECT_ROOT / "figures"
    return Path(folder)


def save(fig, name: str, folder: str | os.PathLike | None = None,
         formats: tuple[str, ...] = ("png", "pdf"), close: bool = True) -> list[Path]:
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
    formats : tuple of str
        Any of ``"png"``, ``"pdf"``, ``"svg"``.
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
    for fmt in formats:
        if fmt not in _METADATA:
            raise ValueError(f"figure format {fmt!r} is not supported; use png, pdf or svg")
        path = out / f"{name}.{fmt}"
        fig.savefig(path, format=fmt, metadata=_METADATA[fmt], bbox_inches="tight")
        written.append(path)
    if close:
        plt.close(fig)
    return written


def show(fig, name: str, folder: str | os.PathLike | None = None,
         formats: tuple[str, ...] = ("png", "pdf")) -> None:
    """Save ``fig`` like :func:`save`, display it once in the notebook, then close it.

    Outside a notebook this is :func:`save`. Returns nothing, so that a notebook cell
    ending in ``show(...)`` prints no file paths (they differ between checkouts).
    """
    save(fig, name, folder=folder, formats=formats, close=False)
    try:
        from IPython import get_ipython
        from IPython.display import display
    except ImportError:  # pragma: no cover - IPython ships with the pinned environment
        get_ipython = None
    if get_ipython is not None and get_ipython() is not None:
        display(fig)
    plt.close(fig)


def fig3(comparison, quantity: str, segment_name: str = "segment"):
    """The paper's Fig. 3 for one trial: (a) COM specific force or (b) angular velocity.

    Three panels (x, y, z of the segment frame B), the inertial sensor solid and the
    markers dashed, samples where a sensor sat at its rail shaded.

    Parameters
    ----------
    comparison : imubio.pipeline.TrialComparison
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
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(6.0, 5.0))
    for k, ax in enumerate(axes):
        ax.plot(c.time, imu[:, k] * scale, color=COLOURS["imu"], label="inertial sensor")
        ax.plot(c.time, mark[:, k] * scale, "--", color=COLOURS["markers"], label="markers")
        if c.saturated.any():
            ax.fill_between(c.time, 0, 1, where=c.saturated, transform=ax.get_xaxis_transform(),
                            color="#f6d7a7", lw=0, label="sensor saturated")
        ax.set_ylabel(f"{'xyz'[k]}_B [{unit}]")
    axes[0].legend(ncol=3, fontsize=7, loc="upper left")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Fig. 3{quantity}: {label} of the {segment_name} — {c.name}")
    return fig
