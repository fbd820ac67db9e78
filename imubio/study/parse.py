"""A study file into a :class:`~imubio.study.records.Study`: :func:`load_study`.

A study is one TOML file naming the recordings of each measurement set (the static
characterisation set, the static poses, the trials), how the optical system gives the
segment (a marker cluster with named anatomical markers, the cluster's own frame, or a
rigid-body pose table), the channels (or CSV columns, HDF5 datasets) that carry the IMU
and their units, the sensor models, the lever arm if measured, and the filter settings.
``data/study.toml`` is the digital twin's; ``data/real/*/study_*.toml`` are real
recordings from other labs; README ("Using your own data") walks through writing one.
Paths inside a study are relative to the study file. Every key a table may hold is
listed in :data:`imubio.study.KEYS`: a key that is not (a typo, a key in the wrong table) is
an error that says which keys the table takes, with a "did you mean".

Here: which tables a study needs, its sets of recordings, and the checks across tables;
each table's own values are :mod:`imubio.study.tables`'s.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from imubio.errors import StudyError
from imubio.study import tables
from imubio.study.locate import read_study_file
from imubio.study.reader import StudyReader, is_number
from imubio.study.records import LANDMARKS, OPENSIM_BODIES, STATIC_POSE_KINDS, SegmentSpec, Study
from imubio.study.sensors import SENSOR_ENV, SENSOR_TABLES, sensor_docs
from imubio.study.sets import recording_set

__all__ = ["load_study", "parse_study"]


def load_study(path: str | os.PathLike | None = None, sensor: str | None = None) -> Study:
    """Read and validate a study file (one sensor's study, for a file listing several).

    Parameters
    ----------
    path : path, optional
        The study TOML file. Default: ``$IMUBIO_STUDY``, else ``data/study.toml``.
    sensor : str, optional
        For a study with several sensors (``[[sensors]]``, :mod:`imubio.study.session`): whose
        study to return. Default: ``$IMUBIO_SENSOR``; a study of one sensor needs none.

    Returns
    -------
    Study
        With every path resolved and checked to exist.

    Raises
    ------
    StudyError
        The file is missing or not TOML, a required key is missing or of the wrong
        kind, a key is not one the table takes (the message lists the valid keys and
        suggests the nearest), or a file it names does not exist. The message names the
        key or file.

    Examples
    --------
    >>> study = load_study()
    >>> study.segment.side, study.segment.kind, len(study.poses) >= 3, study.alignment
    ('right', 'thigh', True, 'static_poses')
    """
    where, doc = read_study_file(path)
    if "sensors" in doc:
        docs = sensor_docs(doc, where)
        from_env = sensor is None and bool(os.environ.get(SENSOR_ENV))
        sensor = sensor if sensor is not None else os.environ.get(SENSOR_ENV) or None
        if sensor is None and len(docs) > 1:
            raise StudyError(f"{where} lists the sensors {', '.join(docs)}; say whose study to read "
                             f"({SENSOR_ENV}=NAME for a notebook, --sensor NAME for imubio export, "
                             "load_study(path, sensor=NAME) in Python), or read them all with "
                             "imubio.study.session.load_session (imubio run runs every sensor)")
        name = sensor if sensor is not None else next(iter(docs))
        if name not in docs:
            given = f" ({SENSOR_ENV}={name})" if from_env else ""
            todo = f"; set {SENSOR_ENV} to one of them" if from_env else ""
            raise StudyError(f"{where} has no sensor {name!r}{given}; it lists {', '.join(docs)}{todo}"
                             + StudyReader(doc, where).suggest(name, docs))
        return parse_study(docs[name], where, sensor=name)
    study = parse_study(doc, where)
    if sensor is not None and sensor != study.sensor_name:
        raise StudyError(f"{where} is a study of one sensor (no [[sensors]] list), the "
                         f"{study.sensor_name!r}; it has no sensor {sensor!r}")
    return study


def parse_study(doc: dict, where: Path, sensor: str | None = None) -> Study:
    """The :class:`Study` a parsed study document describes (``where``: its file, for messages
    and relative paths; ``sensor``: the sensor's name in a study listing several)."""
    try:
        return _parse_study(StudyReader(doc, where), sensor)
    except StudyError as err:
        text = str(err)
        shared = ("filters", "poses", "sit_to_stand", "trials")   # the session's, not the sensor's
        if sensor is None or (any(f"{t}." in text or f"[{t}]" in text for t in shared) and
                              not any(f"{t}." in text or f"[{t}]" in text for t in SENSOR_TABLES)):
            raise
        head = f"{where}: "  # say whose study it is: the sensor, then what was wrong
        text = (f"{head}sensor {sensor!r}: {text[len(head):]}" if text.startswith(head)
                else f"{where}: sensor {sensor!r}: {text}")
        for table in SENSOR_TABLES:  # the sensor's tables are headed [sensors.X] in its file
            text = text.replace(f"[{table}]", f"[sensors.{table}]")
        raise StudyError(text) from None


def _parse_study(reader: StudyReader, sensor: str | None) -> Study:
    doc, where = reader.doc, reader.where

    # A characterisation-only study (a sensor alone: [imu] and [characterisation]) needs no
    # segment, optical data, poses or trials; notebook 01 and the calibration files are its report.
    sensor_only = not any(k in doc for k in ("sit_to_stand", "trials", "poses"))
    if sensor_only and "characterisation" not in doc:
        raise StudyError(f"{where}: the study has no [sit_to_stand] (or [trials]) table and no "
                         "[characterisation]: give the trials to compare, or, for the sensor alone, "
                         "a [characterisation] table (see data/study.toml for a complete example)")
    seg = reader.table("segment", required=not sensor_only)
    kind = reader.choice(seg, "segment.kind", tuple(LANDMARKS), "cluster" if sensor_only and not seg
                         else "thigh")
    side = reader.choice(seg, "segment.side", ("right", "left"), "right")
    optical_t = reader.table("optical", required=False)
    optical = tables.optical_spec(reader, optical_t, kind)
    cluster = tuple(str(c) for c in reader.get(seg, "segment.cluster", list,
                                               [] if optical.source == "pose_table" or sensor_only
                                               else ...))
    if optical.source == "c3d" and len(cluster) < 3 and not sensor_only:
        raise StudyError(f"{where}: segment.cluster names {len(cluster)} marker(s) "
                         f"{list(cluster)}; a rigid cluster needs at least 3")
    if len(set(cluster)) != len(cluster):
        twice = sorted({c for c in cluster if cluster.count(c) > 1})
        raise StudyError(f"{where}: segment.cluster names {twice} more than once; list each "
                         "cluster marker once")
    com_fraction = reader.positive(seg, "segment.com_fraction", 0.4095, allow_zero=True)
    if not 0.0 <= com_fraction <= 1.0:
        raise StudyError(f"{where}: segment.com_fraction is {com_fraction}; "
                         "expected a fraction of the segment length between 0 and 1")
    body = OPENSIM_BODIES.get(kind, "").format(s=side[0]) or None
    segment = SegmentSpec(name=reader.get(seg, "segment.name", str,
                                          "sensor alone" if sensor_only else "segment"), side=side,
                          cluster=cluster, kind=kind, landmarks=tables.landmarks(reader, seg, kind),
                          com_fraction=com_fraction,
                          opensim_body=reader.get(seg, "segment.opensim_body", str, body),
                          exact_axis=tables.exact_axis(reader, seg, kind))

    imu = tables.imu_spec(reader, reader.table("imu"))
    filters = reader.table("filters", required=False)
    cutoff = filters.get("marker_cutoff_hz")
    if cutoff is not None and (not is_number(cutoff) or cutoff <= 0):
        raise StudyError(f"{where}: filters.marker_cutoff_hz is {cutoff!r}; expected a "
                         "positive number in Hz, or leave it out to choose it by residual analysis")
    poses_t = reader.table("poses", required=False)
    lab_vertical = reader.choice(poses_t, "poses.lab_vertical", ("auto", "estimate", "given"), "auto")
    lab_up = reader.numbers(poses_t, "poses.lab_up", 3,
                            "three numbers: the optical frame's up direction, e.g. [0, 0, 1]")
    if lab_up is None:
        lab_up = np.array([0.0, 0.0, 1.0])
    elif np.linalg.norm(lab_up) == 0:
        raise StudyError(f"{where}: poses.lab_up is {list(lab_up)}; it needs a direction")
    char_t = reader.table("characterisation", required=False)
    truth = doc.get("ground_truth")
    if "sit_to_stand" in doc and "trials" in doc:
        raise StudyError(f"{where}: give the trials once, as [sit_to_stand] or as [trials], not both")
    trials_key = "trials" if "trials" in doc else "sit_to_stand"
    trials = (() if sensor_only else
              recording_set(reader, reader.table(trials_key), trials_key, imu.source, optical.source, optical))
    poses = recording_set(reader, poses_t, "poses", imu.source, optical.source, optical) if poses_t else ()
    calibration_file, sections, part_column = tables.calibration_keys(reader, char_t, sensor_only)
    characterisation = (recording_set(reader, char_t, "characterisation", imu.source, None)
                        if char_t and "files" in char_t else ())
    if (sections or part_column) and len(characterisation) != 1:
        raise StudyError(f"{where}: characterisation.sections / part_column describe one recording, "
                         f"but characterisation.files lists {len(characterisation)}; join the "
                         "session into one file, or leave the sections out to find rests and turns")
    noise_t = reader.table("noise", required=False)
    noise = recording_set(reader, noise_t, "noise", imu.source, None) if noise_t else ()
    align_t = reader.table("alignment", required=False)
    alignment = reader.choice(align_t, "alignment.method", ("static_poses", "motion"),
                              "static_poses" if poses else "motion")
    if alignment == "static_poses" and not sensor_only:
        if len(poses) < 3:
            raise StudyError(f"{where}: poses.files lists {len(poses)} recording(s); the sensor-to-"
                             "segment rotation needs at least 3 static poses (the paper uses 5), or "
                             "set [alignment] method = \"motion\" to find it from the trials")
        if kind not in STATIC_POSE_KINDS:
            raise StudyError(f"{where}: static-pose calibration (eq. 1–5 with the anatomical frame) is "
                             f"built for segment.kind = \"thigh\" or \"shank\"; for a {kind!r} set "
                             "[alignment] method = \"motion\"")
    study = Study(
        path=where, name=str(doc.get("name", where.stem)), segment=segment, imu=imu,
        characterisation=characterisation, poses=poses, sit_to_stand=trials, optical=optical,
        alignment=alignment,
        turn_angle_deg=tables.turn_angle(reader, char_t),
        lab_vertical=lab_vertical, lab_up=lab_up / np.linalg.norm(lab_up),
        marker_cutoff_hz=None if cutoff is None else float(cutoff),
        max_gap_s=reader.positive(filters, "filters.max_gap_s", 0.1, allow_zero=True),
        max_delay_s=reader.positive(filters, "filters.max_delay_s", 0.05),
        ground_truth=None if truth is None else reader.existing(str(truth), "ground_truth"),
        calibration_file=calibration_file, sections=sections, part_column=part_column,
        noise=noise, sensor=sensor)
    if study.max_delay_s > 1.0:
        raise StudyError(f"{where}: filters.max_delay_s is {study.max_delay_s} s; it bounds the delay "
                         "between the IMU's and the optical system's clocks searched for, and a "
                         "search over more than 1 s finds spurious matches in repetitive motion. Put "
                         "the IMU's time stamps on the optical clock to within a second instead")
    return study
