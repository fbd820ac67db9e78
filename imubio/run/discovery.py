"""Which notebooks run on what: the suite's notebooks in reading order, and each one's kind.

Which notebooks take a study is said by each notebook's metadata
``{"imubio": {"runs_on": "study" | "session" | "cohort" | "fixed"}}``: ``study`` notebooks run
on one sensor's study (01–04, 07, 08), ``session`` on a study of several sensors with its
joints (09), ``cohort`` on a cohort table (06), ``fixed`` on their own data (05).
A notebook without the marker is classed by its ``parameters`` cell (``study_path`` →
study, ``table_path`` → cohort, else fixed).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from imubio import suite
from imubio.errors import ImubioError
from imubio.files.run_folders import RunError

#: The suite folder (a clone, an ``imubio init`` folder, or the installed copy: :mod:`imubio.suite`).
PROJECT_ROOT = suite.current().root
NOTEBOOKS = suite.current().notebooks
KINDS = ("study", "session", "cohort", "fixed")


def notebook_paths(folder: str | os.PathLike | None = None) -> list[Path]:
    """The suite's notebooks in reading order (their names start with a number)."""
    folder = Path(folder) if folder is not None else NOTEBOOKS
    paths = sorted(folder.glob("[0-9][0-9]_*.ipynb"))
    if not paths:
        raise ImubioError(f"no notebooks named NN_*.ipynb in {folder}")
    return paths


def notebook_kind(nb) -> str:
    """``"study"``, ``"cohort"`` or ``"fixed"``: what a notebook runs on (module notes)."""
    kind = nb.metadata.get("imubio", {}).get("runs_on")
    if kind is not None:
        if kind not in KINDS:
            raise ImubioError(f"notebook metadata imubio.runs_on is {kind!r}; use one of {KINDS}")
        return kind
    params = next((c.source for c in nb.cells if "parameters" in c.metadata.get("tags", [])), "")
    if re.search(r"^\s*study_path\s*=", params, re.M):
        return "study"
    if re.search(r"^\s*table_path\s*=", params, re.M):
        return "cohort"
    return "fixed"


#: The study's sets a study notebook may need (its metadata ``imubio.needs``).
STUDY_SETS = ("characterisation", "poses", "sit_to_stand")


def notebook_needs(nb) -> tuple[tuple[str, ...], str | None]:
    """What a study notebook needs: the study's sets (``imubio.needs`` in its metadata) and the
    chain it reports on (``imubio.alignment``: ``"static_poses"``, ``"motion"``, or None for either)."""
    meta = nb.metadata.get("imubio", {})
    return tuple(meta.get("needs", STUDY_SETS)), meta.get("alignment")


def study_notebooks(study, folder: str | os.PathLike | None = None) -> list[Path]:
    """The study notebooks (in order) that ``study`` supports: those whose sets it has and whose
    chain it runs (01 with a characterisation set; 02-04 and 07 with static poses and trials;
    the report 08 for trials aligned from motion).

    Raises
    ------
    RunError
        No notebook fits the study; the message says what each would need.
    """
    import nbformat

    has = {s for s in STUDY_SETS if getattr(study, s)}
    fits, wants = [], []
    for path in notebooks_of_kind("study", folder):
        needs, alignment = notebook_needs(nbformat.read(path, as_version=4))
        if set(needs) <= has and alignment in (None, study.alignment):
            fits.append(path)
        wants.append(f"{path.stem} needs [{'], ['.join(needs)}]" + (f" with {alignment}" if alignment else ""))
    if not fits:
        raise RunError(f"no notebook fits the study {study.name!r} (it has {sorted(has) or 'no sets'}, "
                       f"alignment {study.alignment}): " + "; ".join(wants))
    return fits


def session_notebooks(session, folder: str | os.PathLike | None = None) -> list[Path]:
    """The session notebooks (``runs_on: session``, in order) that ``session`` supports: those
    whose ``imubio.needs`` (``"joints"``) it has (09 for a session with ``[[joints]]``)."""
    import nbformat

    has = {"joints"} if session.joints else set()
    return [p for p in notebooks_of_kind("session", folder)
            if set(nbformat.read(p, as_version=4).metadata.get("imubio", {}).get("needs", ())) <= has]


def notebooks_of_kind(kind: str, folder: str | os.PathLike | None = None) -> list[Path]:
    """The notebooks (in order) that run on ``kind``."""
    import nbformat

    return [p for p in notebook_paths(folder) if notebook_kind(nbformat.read(p, as_version=4)) == kind]


