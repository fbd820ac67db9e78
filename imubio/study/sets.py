"""A study's measurement sets: each ``files = [...]`` list into its recordings.

The sets are ``[poses]``, ``[sit_to_stand]`` (or ``[trials]``), ``[characterisation]`` and ``[noise]``;
each recording is a :class:`~imubio.study.records.Recording`.

An entry is a file name (its kind from its suffix, ``imu.source`` and ``optical.source``) or a table
of :data:`imubio.study.study_schema.RECORDING`'s keys; each recording gets a unique name, and
every file it needs must exist and belong to it alone.
"""

from __future__ import annotations

import os
from pathlib import Path

from imubio.errors import StudyError
from imubio.study.reader import StudyReader
from imubio.study.records import MARKER_FILE_KEYS, OpticalSpec, Recording
from imubio.study.study_schema import RECORDING

__all__ = ["recording_set"]

_RECORDING_KEYS = tuple(RECORDING)


def recording_set(reader: StudyReader, table: dict, key: str, imu_source: str,  # noqa: C901 (each file kind of an entry)
                  optical_source: str | None, optical: OpticalSpec | None = None) -> tuple[Recording, ...]:
    """The recordings of one set; ``optical_source`` None: the set needs no optical data.

    Each entry is a file name or a table ``{ c3d = ..., csv = ..., hdf5 = ...,
    pose = ..., name = ... }``. Names are the files' stems, or, where two files of the
    set share a stem (``day1/sts.c3d``, ``day2/sts.c3d``), their paths within the study
    (``day1_sts``); a file listed twice is refused.
    """
    files = reader.get(table, f"{key}.files", list)
    imu_source = imu_source if imu_source in ("c3d", "csv", "hdf5") else "imu"  # a vendor's file: imu = ...
    marker_layout = optical.layout if optical is not None and optical.source == "c3d" else None
    marker_unit = optical.position_unit if optical is not None else "mm"
    if not files:
        raise StudyError(f"{reader.where}: {key}.files is empty")
    entries = []
    for entry in files:
        if isinstance(entry, str):
            suffix = Path(entry).suffix.lower()
            kind = {".c3d": "c3d", ".trc": "trc", ".h5": "hdf5", ".hdf5": "hdf5"}.get(suffix, "csv")
            kind = "imu" if imu_source == "imu" and kind in ("csv", "hdf5") else kind
            entry = {kind: entry}
        if not isinstance(entry, dict) or not entry or not set(entry) <= set(_RECORDING_KEYS):
            raise StudyError(f"{reader.where}: {key}.files has {entry!r}; each entry is a file name "
                             f"or a table with the keys {', '.join(_RECORDING_KEYS)}")
        paths = {k: reader.existing(str(v), f"{key}.files") for k, v in entry.items() if k != "name"}
        given_markers = [k for k in MARKER_FILE_KEYS if k in paths and k != imu_source]
        if len(given_markers) > 1:
            raise StudyError(f"{reader.where}: {key}.files entry {entry!r} names {given_markers} for "
                             "the markers; give one marker file per recording")
        needs = [imu_source]
        if optical_source is not None:
            needs.append({"c3d": "c3d", "pose_table": "pose"}[optical_source])
        for need in needs:
            if need == "c3d" and need != imu_source and given_markers:
                continue  # the markers from a TRC or marker CSV instead of a C3D file
            if need not in paths:
                why = ("the IMU" if need == imu_source else "the optical data")
                raise StudyError(f"{reader.where}: {key}.files entry {entry!r} names no {need} file "
                                 f"for {why} (imu.source = {imu_source!r}, optical.source = "
                                 f"{optical_source!r})")
        entries.append((entry, paths))
    firsts = [next(iter(p.values())) for _, p in entries]
    seen = {}
    for i, (_, paths) in enumerate(entries):
        for role, path in paths.items():  # each file belongs to one recording (a pose table too)
            if seen.get(path, i) != i:
                raise StudyError(f"{reader.where}: {key}.files lists {path.name} twice (as the "
                                 f"{role} file of entries {seen[path] + 1} and {i + 1}); list each "
                                 "recording once, each with its own files")
            seen[path] = i
    stems = [p.stem for p in firsts]
    out = []
    for (entry, paths), first, stem in zip(entries, firsts, stems, strict=True):
        name = entry.get("name")
        if not name:
            name = stem
            if stems.count(stem) > 1:  # the path within the study tells them apart
                rel = os.path.relpath(first.with_suffix(""), reader.where.parent.resolve())
                name = rel.replace(os.sep, "_").replace("..", "up")
        out.append(Recording(name=str(name), c3d=paths.get("c3d"), csv=paths.get("csv"),
                             hdf5=paths.get("hdf5"), pose=paths.get("pose"), trc=paths.get("trc"),
                             markers_csv=paths.get("markers_csv"), imu=paths.get("imu"),
                             marker_layout=marker_layout,
                             marker_unit=marker_unit))
    names = [r.name for r in out]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise StudyError(f"{reader.where}: {key}.files gives two recordings the name(s) {twice}; "
                         "give each a unique name = ...")
    return tuple(out)
