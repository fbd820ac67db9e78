"""The suite's figure style, and the one ``save`` that writes a figure byte-identically on rerun.

Figures are written as PNG (for reading) and PDF (for papers) with their metadata
stripped, so a rerun on the same pinned environment writes the same bytes. The
output folder is ``figures/`` at the project root, or the folder named by the
environment variable ``IMUBIO_FIGURES`` (the browser test writes elsewhere so that
it never touches the committed figures).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import matplotlib.pyplot as plt

from imubio import suite

__all__ = ["PROJECT_ROOT", "STYLE", "COLOURS", "FORMATS_ENV", "apply_style", "figure_formats",
           "figures_folder", "save", "show"]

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
    try:  # here, not at the top: a script or a test saving figures never pays IPython's import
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

