"""Where the suite lives: a clone, a folder written by ``imubio init``, or the installed package.

The suite is one folder holding ``notebooks/`` (the ``NN_*.ipynb``), ``data/`` (the
twin's study ``data/study.toml``, the real recordings ``data/real/``, the cohort table
``data/cohort/``) and ``figures/``. :func:`current` finds it, first match wins:

1. ``folder`` — a folder written by ``imubio init DIR`` (it holds :data:`MARKER`) that is
   the working directory or one of its parents. The notebooks' kernels start in
   ``DIR/notebooks``, so they find the same folder as the command that started them.
2. ``checkout`` — the clone the package is imported from (``pyproject.toml`` and
   ``notebooks/`` beside ``imubio/``): a clone works as it always has.
3. ``installed`` — the copy inside the installed package (``imubio/notebooks`` and
   ``imubio/data`` in ``site-packages``), read-only. ``run`` and ``cohort`` execute its
   notebooks into their ``--out``; ``reproduce``, which writes notebooks and figures in
   place, asks for ``imubio init DIR`` first.

The wheel carries the notebooks and the real recordings (with their licences) but not the
twin's recordings: :func:`init` writes those with :func:`imubio.twin.generate`, which
rebuilds them (the recordings byte for byte). ``docs/package.md`` says why.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

from imubio.errors import ImubioError

#: The installed package's folder (in a wheel it also holds ``notebooks/`` and ``data/``).
PACKAGE = Path(__file__).resolve().parent
#: Written by :func:`init` into the folder it makes; marks that folder as a suite.
MARKER = "imubio-suite.json"
#: The files of ``data/`` that ship with the suite (globs relative to ``data/``): the real
#: recordings with their licences, READMEs and the script that cut them, and the committed cohort table. The twin's
#: own files are not among them (:func:`init` generates them). pyproject's package-data
#: for ``imubio.data`` lists the same globs (tests/test_package.py holds them equal).
SHIPPED_DATA = ("real/*.md", "real/*.py", "real/*/*", "cohort/*")
#: The notebooks that ship (glob relative to ``notebooks/``).
SHIPPED_NOTEBOOKS = "[0-9][0-9]_*.ipynb"


class SuiteError(ImubioError):
    """The suite's folder cannot be found, written or used as asked."""


@dataclass(frozen=True)
class Suite:
    """A suite folder and how it was found (``"folder"``, ``"checkout"`` or ``"installed"``)."""

    root: Path
    kind: str

    @property
    def notebooks(self) -> Path:
        return self.root / "notebooks"

    @property
    def data(self) -> Path:
        return self.root / "data"

    @property
    def default_study(self) -> Path:
        """The twin's study file (``data/study.toml``; absent from the installed copy)."""
        return self.data / "study.toml"

    @property
    def writable(self) -> bool:
        """False for the installed package's copy: it belongs to the environment, not the user."""
        return self.kind != "installed"

    @property
    def figures(self) -> Path:
        """``figures/`` of the suite; for the installed copy, ``figures/`` of the working directory."""
        return self.root / "figures" if self.writable else Path.cwd() / "figures"


def _checkout() -> Path | None:
    """The clone holding this package, or None (installed from a wheel)."""
    root = PACKAGE.parent
    if (root / "pyproject.toml").is_file() and (root / "notebooks").is_dir():
        return root
    return None


def find(cwd: str | os.PathLike | None = None) -> Suite:
    """The suite seen from ``cwd`` (default: the working directory); see the module notes.

    Examples
    --------
    In a clone (where the doctests run), from a folder that is not an ``init`` folder:

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     found = find(tmp)
    >>> found.kind, found.notebooks == found.root / "notebooks", found.writable
    ('checkout', True, True)
    """
    start = Path(cwd if cwd is not None else Path.cwd()).resolve()
    for folder in (start, *start.parents):
        if (folder / MARKER).is_file():
            return Suite(folder, "folder")
    checkout = _checkout()
    if checkout is not None:
        return Suite(checkout, "checkout")
    return Suite(PACKAGE, "installed")


@functools.cache
def current() -> Suite:
    """The suite of this process, found once from the working directory at first use."""
    return find()


def shipped() -> Suite:
    """The suite as shipped, which :func:`init` copies: the clone, else the installed package."""
    checkout = _checkout()
    return Suite(checkout, "checkout") if checkout is not None else Suite(PACKAGE, "installed")


def shipped_files(source: Suite | None = None) -> list[str]:
    """The files :func:`init` copies from ``source`` (default :func:`shipped`), relative to its root."""
    source = source or shipped()
    files = sorted(source.notebooks.glob(SHIPPED_NOTEBOOKS))
    for pattern in SHIPPED_DATA:
        files += sorted(p for p in source.data.glob(pattern)
                        if p.is_file() and "__pycache__" not in p.relative_to(source.data).parts)
    return [p.relative_to(source.root).as_posix() for p in files]
