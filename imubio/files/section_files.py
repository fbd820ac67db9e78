"""A calibration session's sections, as imucal marks them: which samples are which pose or turn.

An operator marks a Ferraris session (each axis up and down, one turn about each axis) either
as a section list beside the recording (:func:`read_section_list`: imucal's JSON or CSV of
start and end samples) or as a label column in the recording itself (:func:`read_label_column`,
then :func:`sections_from_labels`). Either gives each section's samples as a ``slice`` for
:func:`imubio.characterisation.characterise_sections`.

Errors are :class:`~imubio.errors.CSVError`, naming the file, the section or line, and what to do.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from imubio.errors import CSVError
from imubio.files.tables import TableLayout, TextTable

__all__ = ["FERRARIS_SECTIONS", "read_section_list", "read_label_column", "sections_from_labels"]

#: The sections of a Ferraris session as imucal names them: each axis up (``_p``) and down
#: (``_a``), and one turn about each axis.
FERRARIS_SECTIONS = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a", "x_rot", "y_rot", "z_rot")


def read_section_list(path: str | os.PathLike) -> dict[str, slice]:
    """A session's sections, as imucal saves them: start and end sample of each, JSON or CSV.

    JSON: ``{"x_p": {"start": 540, "end": 1271}, ...}``; CSV: a header row with a first
    (label) column and ``start`` and ``end`` columns (``section_list.to_csv()`` in imucal).
    ``start``/``end`` are row positions in the recording, ``end`` excluded (imucal's
    ``data.iloc[start:end]``).

    Returns
    -------
    dict of str to slice

    Raises
    ------
    CSVError
        The file cannot be read, a section lacks start or end, a start/end is not a
        whole number ≥ 0, or end ≤ start (names the file and the section).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "sections.csv"
    >>> _ = p.write_text(",start,end\\nx_p,10,200\\nx_rot,300,420\\n")
    >>> read_section_list(p)
    {'x_p': slice(10, 200, None), 'x_rot': slice(300, 420, None)}
    """
    path = Path(path)
    if not path.is_file():
        raise CSVError(f"{path}: no such section list")
    if path.suffix.lower() == ".json":
        try:
            doc = json.loads(path.read_text(encoding="utf-8-sig"))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise CSVError(f"{path}: not a JSON section list ({err})") from None
        if not isinstance(doc, dict) or not all(isinstance(v, dict) for v in doc.values()):
            raise CSVError(f"{path}: a JSON section list maps each section to "
                           "{\"start\": ..., \"end\": ...}")
        rows = {str(k): (v.get("start"), v.get("end")) for k, v in doc.items()}
    else:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            table = list(csv.reader(fh))
        if not table:
            raise CSVError(f"{path}: the section list is empty")
        head = [h.strip() for h in table[0]]
        if "start" not in head or "end" not in head:
            raise CSVError(f"{path}: a CSV section list has a label column and the columns start and "
                           f"end; its header is {head}")
        i0, i1 = head.index("start"), head.index("end")
        rows = {r[0].strip(): (r[i0].strip(), r[i1].strip()) for r in table[1:] if r and r[0].strip()}
    out = {}
    for name, (start, end) in rows.items():
        try:
            a, b = int(str(start)), int(str(end))
        except (TypeError, ValueError):
            raise CSVError(f"{path}: section {name!r} has start {start!r} and end {end!r}; expected "
                           "whole sample numbers") from None
        if a < 0 or b <= a:
            raise CSVError(f"{path}: section {name!r} runs from sample {a} to {b}; a section needs "
                           "0 ≤ start < end")
        out[name] = slice(a, b)
    return out


def read_label_column(path: str | os.PathLike, column: str, layout: TableLayout | None = None) -> np.ndarray:
    """One text column of a table (e.g. imucal's annotated ``part`` column), shape (N,), as str."""
    table = TextTable(Path(path), layout or TableLayout())
    col = table.df[table.index_of(column, "section label column")]
    if col.isna().any():
        row = int(np.flatnonzero(col.isna().to_numpy())[0])
        raise CSVError(f"{path}: section label column {column!r} is empty on line {table.line(row)}; "
                       "every sample of an annotated session belongs to a section")
    return col.astype(str).str.strip().to_numpy()


def sections_from_labels(labels: Sequence[str], where: str = "the session") -> dict[str, slice]:
    """Each label's run of samples in an annotated session (its sections back to back).

    Raises
    ------
    CSVError
        A label that occurs in two separate runs (the sections must be contiguous).

    Examples
    --------
    >>> sections_from_labels(["x_p", "x_p", "x_a", "x_rot", "x_rot"])
    {'x_p': slice(0, 2, None), 'x_a': slice(2, 3, None), 'x_rot': slice(3, 5, None)}
    """
    lab = np.asarray(labels, dtype=str)
    if lab.size == 0:
        return {}
    edges = np.flatnonzero(lab[1:] != lab[:-1]) + 1
    starts, stops = np.r_[0, edges], np.r_[edges, lab.size]
    out = {}
    for a, b in zip(starts, stops, strict=True):
        name = str(lab[a])
        if name in out:
            raise CSVError(f"{where}: section {name!r} occurs twice (samples {out[name].start}–"
                           f"{out[name].stop} and {a}–{b}); each section must be one run of samples")
        out[name] = slice(int(a), int(b))
    return out
