"""The chain computed once per run: a result file the notebooks of one run share.

``imubio run`` and ``make reproduce`` compute the study's chain once
(:func:`compute`), store it in their working folder, and point the notebooks at it
through ``$IMUBIO_CHAIN_CACHE``; a notebook asks :func:`chain_result`, which returns the
stored result when it belongs to this very study and library, and computes the chain
itself otherwise (a notebook opened by hand, or a cache of anything else).

The key (:func:`study_key`) is a SHA-256 of the library's source files and version, the
study file's bytes and the bytes of every file the study names (every recording, the
ground truth): a cache of another study, of an edited recording or of another library is
never used. The warnings the chain raised are stored with it and raised again on a hit,
so a notebook shows the same output either way.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import warnings
from pathlib import Path

from imubio import __version__
from imubio.chains import pipeline
from imubio.contract import ChainResult

__all__ = ["ENV", "study_key", "compute", "load", "chain_result"]

#: The environment variable that names a run's cache file (or files, one a sensor, ``os.pathsep`` between).
ENV = "IMUBIO_CHAIN_CACHE"
_PACKAGE = Path(__file__).resolve().parents[1]  # all of imubio: any change to the code recomputes


def _library_digest() -> bytes:

    h = hashlib.sha256(__version__.encode())
    for path in sorted(_PACKAGE.rglob("*.py")):
        h.update(path.relative_to(_PACKAGE).as_posix().encode())
        h.update(path.read_bytes())
    return h.digest()


def study_key(study) -> str:
    """SHA-256 (hex) of the library, the study file and every file the study names."""
    h = hashlib.sha256(_library_digest())
    for path in study.input_files():
        h.update(str(path).encode())
        h.update(path.read_bytes() if path.is_file() else b"<missing>")
    h.update(repr(study).encode())  # a study edited in memory (dataclasses.replace) is another study
    return h.hexdigest()


def compute(study, path: str | os.PathLike, progress: bool = False) -> ChainResult:
    """Run the chain on ``study`` (``pipeline.run``), store it at ``path``, and return it.

    Warnings are raised as they arise (the caller sees them) and stored for :func:`load`.
    """

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = pipeline.run(study, progress=progress)
    shown = [(w.category, str(w.message), w.filename, w.lineno) for w in caught]
    for category, message, filename, lineno in shown:
        warnings.warn_explicit(message, category, filename, lineno)
    # the tables every report asks for (metrics, trial figures, featured trials), computed once
    # here and pickled with the result, rather than once in each notebook that reads it
    result.featured_trials()
    with open(path, "wb") as f:
        pickle.dump({"key": study_key(study), "result": result, "warnings": shown}, f)
    return result


def load(study, path: str | os.PathLike | None = None) -> ChainResult | None:
    """The stored result for ``study`` at ``path`` (default ``$IMUBIO_CHAIN_CACHE``: one file, or
    several joined by ``os.pathsep``, one a sensor of a session), with its warnings raised
    again; None when no such file holds this study's result."""
    paths = [path] if path is not None else (os.environ.get(ENV) or "").split(os.pathsep)
    key = None
    for one in paths:
        if not one or not Path(one).is_file():
            continue
        with open(one, "rb") as f:
            stored = pickle.load(f)  # written by this run's own compute(), never a user's file
        key = key or study_key(study)
        if stored.get("key") == key:
            for category, message, filename, lineno in stored["warnings"]:
                warnings.warn_explicit(message, category, filename, lineno)
            return stored["result"]
    return None


def chain_result(study) -> ChainResult:
    """The chain's result on ``study``: this run's stored one when it is for this study, else computed."""
    cached = load(study)
    if cached is not None:
        return cached

    return pipeline.run(study)
