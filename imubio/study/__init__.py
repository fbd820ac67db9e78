"""Study files: which recordings make up a study and how to read them.

A study is one TOML file naming the recordings of each measurement set (the static
characterisation set, the static poses, the trials), how the optical system gives the
segment (a marker cluster with named anatomical markers, the cluster's own frame, or a
rigid-body pose table), the channels (or CSV columns, HDF5 datasets) that carry the IMU
and their units, the sensor models, the lever arm if measured, and the filter settings.
``data/study.toml`` is the digital twin's; ``data/real/*/study_*.toml`` are real
recordings from other labs; README ("Using your own data") walks through writing one.
Paths inside a study are relative to the study file. Every key a table may hold is
listed in :data:`KEYS`: a key that is not (a typo, a key in the wrong table) is an error
that says which keys the table takes, with a "did you mean".

Every notebook reads the study named by the environment variable ``IMUBIO_STUDY``
(default ``data/study.toml`` of the suite folder, :mod:`imubio.suite`: the clone, or a
folder written by ``imubio init``). A relative ``IMUBIO_STUDY`` is looked up from the
working directory first, then from the suite folder, so the same value works from the
shell and from a kernel whose working directory is ``notebooks/``.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imubio import suite
from imubio.errors import StudyError
from imubio.files.imu_files import TableLayout
from imubio.study import study_schema
from imubio.study.truth import TwinTruth
from imubio.units import ACCEL_UNITS, GYRO_UNITS, RAW_UNITS, STANDARD_GRAVITY

#: The suite folder (:mod:`imubio.suite`) and its twin study, the notebooks' default.
PROJECT_ROOT = suite.current().root
DEFAULT_STUDY = suite.current().default_study

_LAYOUT_KEYS = tuple(study_schema.SCHEMA["imu.layout"])
#: Every key each table of a study file may hold (``imu.layout`` and ``optical.layout``
#: are sub-tables describing a CSV file), with what each means: :mod:`imubio.study.study_schema`.
KEYS = study_schema.KEYS
#: The tables each sensor of a study listing several holds (``[[sensors]]``); the rest (the
#: poses, the trials, the filters) is shared by every sensor.
SENSOR_TABLES = KEYS["sensors"][1:]
#: The environment variable naming whose study :func:`load_study` reads from a study of several sensors.
SENSOR_ENV = "IMUBIO_SENSOR"
_SENSOR_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
#: Names a sensor may not take: a run folder holds them beside the sensors' folders.
_RESERVED_SENSOR_NAMES = ("figures",)
#: The anatomical markers each segment kind's frame is built from (roles, in order).
LANDMARKS = {
    "thigh": ("proximal", "lateral_distal", "medial_distal"),
    "shank": ("lateral_malleolus", "medial_malleolus", "lateral_condyle", "medial_condyle"),
    "foot": ("toe", "heel", "fifth_metatarsal"),
    "pelvis": ("right_asis", "left_asis", "right_psis", "left_psis"),
    "cluster": (),
    "rigid_body": (),
}
#: Segment kinds the static-pose chain (eq. 1–5, :mod:`imubio.chains.pipeline`) builds B for.
STATIC_POSE_KINDS = ("thigh", "shank")
_RECORDING_KEYS = tuple(study_schema.RECORDING)
#: The keys of a recording that hold its markers (any one of them; see :mod:`imubio.files.marker_files`).
MARKER_FILE_KEYS = ("c3d", "trc", "markers_csv")
#: The OpenSim body a segment kind's sensor is exported on (``segment.opensim_body``), per side.
#: Which landmark direction each segment kind's frame keeps exactly unless ``segment.exact_axis``
#: says otherwise (:data:`imubio.markers.EXACT_AXES`): Wu et al. (2002) keep the thigh's long axis
#: and the shank's malleolar line. The other kinds' frames have one definition each.
EXACT_AXIS_DEFAULTS = {"thigh": "long", "shank": "mediolateral"}
OPENSIM_BODIES = {"thigh": "femur_{s}", "shank": "tibia_{s}", "foot": "calcn_{s}", "pelvis": "pelvis"}


@dataclass(frozen=True)
class Recording:
    """One recording of a study: the files that hold it.

    ``c3d`` holds the markers (and, when ``imu.source = "c3d"``, the IMU as analog
    channels); ``trc`` (OpenSim's marker text) or ``markers_csv`` (a marker table laid
    out as ``marker_layout`` says, in ``marker_unit``) hold the markers instead; ``csv`` or
    ``hdf5`` holds the IMU when the lab logs it apart (``imu``: a vendor's file, ``imu.source``
    naming the vendor); ``pose`` is a rigid-body pose table
    (``optical.source = "pose_table"``). ``name`` is unique within its set: the file's
    stem, or its path within the study when stems repeat.
    """

    name: str
    c3d: Path | None = None
    csv: Path | None = None
    hdf5: Path | None = None
    pose: Path | None = None
    trc: Path | None = None
    markers_csv: Path | None = None
    imu: Path | None = None
    marker_layout: TableLayout | None = None
    marker_unit: str = "mm"

    @property
    def markers_file(self) -> Path | None:
        """The file that holds the recording's markers (C3D, TRC or marker CSV), if any."""
        return self.trc or self.markers_csv or self.c3d


@dataclass(frozen=True)
class SegmentSpec:
    """How the segment frame B is built (see ``docs/frames.md``).

    ``kind`` is ``"thigh"`` (the paper's), ``"shank"``, ``"foot"``, ``"pelvis"`` (from the
    anatomical markers :data:`LANDMARKS` names), ``"cluster"`` (the cluster's own frame,
    made consistent between left and right) or ``"rigid_body"`` (the optical system's
    pose table). ``landmarks`` maps each role to the study's marker label. ``exact_axis``
    (thigh and shank) says which landmark direction B keeps exactly: ``"long"`` (y, distal
    to proximal) or ``"mediolateral"`` (z), the other made normal to it.
    """

    name: str
    side: str
    cluster: tuple[str, ...]
    kind: str = "thigh"
    landmarks: dict = field(default_factory=dict)
    com_fraction: float = 0.4095
    opensim_body: str | None = None
    #: the landmark direction the frame keeps exactly (thigh and shank: :data:`EXACT_AXIS_DEFAULTS`
    #: unless the study says; None for kinds with one definition)
    exact_axis: str | None = None

    @property
    def anatomical(self) -> tuple[str, ...]:
        """The anatomical marker labels in the order :data:`LANDMARKS` gives for the kind."""
        return tuple(self.landmarks[role] for role in LANDMARKS[self.kind])

    @property
    def proximal(self) -> str:
        return self.landmarks["proximal"]

    @property
    def lateral_distal(self) -> str:
        return self.landmarks["lateral_distal"]

    @property
    def medial_distal(self) -> str:
        return self.landmarks["medial_distal"]


@dataclass(frozen=True)
class OpticalSpec:
    """How the optical system gives the segment: C3D markers, or a rigid-body pose table."""

    source: str = "c3d"
    quat_columns: tuple[str, ...] = ()
    position_columns: tuple[str, ...] = ()
    position_unit: str = "m"
    scalar_last: bool = False
    layout: TableLayout = TableLayout()
    #: HDF5 pose files: the attribute holding their rate [Hz]; None: the IMU's (``imu.rate_attribute``)
    rate_attribute: str | None = None


@dataclass(frozen=True)
class ImuSpec:
    """Where the IMU signals are and in what units.

    ``accel_units`` / ``gyro_units`` are keys of :data:`ACCEL_UNITS` / :data:`GYRO_UNITS`;
    ``units`` is ``"V"``, ``"counts"`` or ``"SI"`` when both channels are, else ``"mixed"``.
    ``accel_counts_per_si`` / ``gyro_counts_per_si`` are the nominal scales of channels in
    counts [counts per m/s², counts per rad/s] (from ``accel_counts_per_g`` /
    ``gyro_counts_per_dps`` or the range and bit depth), used only to recognise poses and
    turns, never in a result; ``sensor_id`` names the unit (checked against a calibration
    file's).
    """

    source: str
    accel_channels: tuple[str, ...]
    gyro_channels: tuple[str, ...]
    accel_model: str
    gyro_model: str
    accel_units: str = "V"
    gyro_units: str = "V"
    lever_arm_B: np.ndarray | None = None
    layout: TableLayout = TableLayout()
    rate_attribute: str = "sampling_rate"
    accel_rails: tuple[float, float] | None = None
    gyro_rails: tuple[float, float] | None = None
    accel_counts_per_si: float | None = None
    gyro_counts_per_si: float | None = None
    sensor_id: str | None = None
    #: whether the study named ``accel_model`` / ``gyro_model`` (else the paper's stand in, and
    #: for channels in SI units no rails are assumed: :func:`imubio.study.recordings.sensor_specs`)
    models_named: tuple[bool, bool] = (True, True)
    #: a vendor's file (``source`` a key of :data:`imubio.files.vendor_files.VENDORS`): the sensor in a file of
    #: several, the units its channels are in where the file does not say, and the rate where nothing gives it
    device: str | None = None
    file_units: tuple[str | None, str | None] = (None, None)
    rate_hz: float | None = None
    #: ``"optical"``: the IMU's times are the optical system's (C3D analogs, a shared trigger);
    #: ``"own"``: its own clock, brought onto the optical one per trial (:mod:`imubio.chains.clocks`)
    clock: str = "optical"
    #: the IMU clock minus the optical clock [s] when the study gives it (``imu.time_offset_s``)
    time_offset_s: float | None = None
    #: a sync pulse both systems recorded: the IMU file's column and the C3D's analog channel
    sync_column: str | None = None
    optical_sync: str | None = None

    @property
    def vendor(self) -> bool:
        """Whether the IMU is a vendor's file (read by :mod:`imubio.files.vendor_files`)."""
        return self.source not in ("c3d", "csv", "hdf5")

    @property
    def units(self) -> str:
        if self.accel_units == self.gyro_units and self.accel_units in RAW_UNITS:
            return self.accel_units
        if (self.accel_units, self.gyro_units) == ("m/s^2", "rad/s"):
            return "SI"
        return "mixed"

    @property
    def csv_time_column(self) -> str | None:
        return self.layout.time_column


@dataclass(frozen=True)
class Study:
    """A parsed, validated study file. Build it with :func:`load_study`.

    ``characterisation`` and ``poses`` may be empty: without a static set the datasheet
    model stands in for the sensor's characterisation, and without static poses R_B_S is
    found from motion (``alignment = "motion"``).
    """

    path: Path
    name: str
    segment: SegmentSpec
    imu: ImuSpec
    characterisation: tuple[Recording, ...]
    poses: tuple[Recording, ...]
    sit_to_stand: tuple[Recording, ...]
    optical: OpticalSpec = OpticalSpec()
    alignment: str = "static_poses"
    turn_angle_deg: float = 360.0
    lab_vertical: str = "auto"
    lab_up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    marker_cutoff_hz: float | None = None
    max_gap_s: float = 0.1
    max_delay_s: float = 0.05
    ground_truth: Path | None = None
    calibration_file: Path | None = None
    sections: Path | None = None
    part_column: str | None = None

    #: Long still recordings of the sensor alone (``[noise]``): its noise by Allan deviation.
    noise: tuple[Recording, ...] = ()
    #: The sensor's name in a study listing several (``[[sensors]]``), else None.
    sensor: str | None = None

    @property
    def sensor_name(self) -> str:
        """The sensor's name (``[[sensors]]``), or the segment's for a study of one sensor."""
        return self.sensor or self.segment.name

    @property
    def characterisation_only(self) -> bool:
        """A sensor alone: a characterisation set (or calibration file), no poses, no trials."""
        return not self.sit_to_stand and not self.poses

    @property
    def trials(self) -> tuple[Recording, ...]:
        """The trials compared (the paper's sit-to-stand trials; ``[trials]`` in a study file)."""
        return self.sit_to_stand

    @property
    def root(self) -> Path:
        """The folder the study's paths are relative to."""
        return self.path.parent

    def input_files(self) -> list[Path]:
        """Every file the study reads, in a fixed order: the study file, each recording's files,
        the ground truth, the calibration and sections files. What a run's result depends on
        (:mod:`imubio.chains.chain_cache`), and what no run may write over (:mod:`imubio.files.run_folders`)."""
        files = [Path(self.path)] if self.path is not None else []
        for recs in (self.characterisation, self.noise, self.poses, self.sit_to_stand):
            for rec in recs:
                files += [v for f in dataclasses.fields(rec) if isinstance(v := getattr(rec, f.name), Path)]
        files += [Path(p) for p in (self.ground_truth, self.calibration_file, self.sections) if p is not None]
        return list(dict.fromkeys(files))

    def truth(self) -> TwinTruth | None:
        """The ground truth (twin only): its parameters and each trial's true series; None for a
        lab's own study."""
        if self.ground_truth is None:
            return None
        return TwinTruth(json.loads(self.ground_truth.read_text()),
                         {rec.name: self.truth_series_path(rec) for rec in self.sit_to_stand})

    def recording(self, name: str) -> Recording:
        """The sit-to-stand recording called ``name`` (a ``StudyError`` lists the names if none)."""
        for rec in self.sit_to_stand:
            if rec.name == name:
                return rec
        raise StudyError(f"no sit-to-stand trial {name!r} in the study; it has "
                         f"{', '.join(r.name for r in self.sit_to_stand)}")

    def truth_series_path(self, recording: Recording) -> Path | None:
        """The ground-truth time series of a sit-to-stand recording, if the study has one."""
        if self.ground_truth is None:
            return None
        path = self.ground_truth.parent / f"{recording.name}.csv"
        return path if path.exists() else None


def study_path(path: str | os.PathLike | None = None) -> Path:
    """Resolve the study file to use: ``path``, else ``$IMUBIO_STUDY``, else the default.

    Raises
    ------
    StudyError
        ``IMUBIO_STUDY`` is set but empty, or names a folder rather than a study file.

    Examples
    --------
    >>> study_path().name
    'study.toml'
    """
    given = path if path is not None else os.environ.get("IMUBIO_STUDY")
    if given is None:
        return DEFAULT_STUDY
    if not str(given).strip():
        raise StudyError("IMUBIO_STUDY is set but empty; name your study's TOML file "
                         f"(IMUBIO_STUDY=path/to/study.toml), or unset it to use {DEFAULT_STUDY}")
    candidate = Path(given).expanduser()
    if not (candidate.is_absolute() or candidate.exists()) and (PROJECT_ROOT / candidate).exists():
        candidate = PROJECT_ROOT / candidate
    candidate = candidate.resolve()
    if candidate.is_dir():
        tomls = sorted(p.name for p in candidate.glob("*.toml"))
        has = f"it holds {', '.join(tomls)}" if tomls else "it holds no .toml file"
        raise StudyError(f"the study {str(candidate)!r} is a folder, not a study file ({has}); "
                         "name the study's .toml file itself")
    return candidate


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
                             + _Reader(doc, where).suggest(name, docs))
        return parse_study(docs[name], where, sensor=name)
    study = parse_study(doc, where)
    if sensor is not None and sensor != study.sensor_name:
        raise StudyError(f"{where} is a study of one sensor (no [[sensors]] list), the "
                         f"{study.sensor_name!r}; it has no sensor {sensor!r}")
    return study


def read_study_file(path: str | os.PathLike | None = None) -> tuple[Path, dict]:
    """The study file's resolved path and its parsed TOML (errors say what to do)."""
    where = study_path(path)
    if not where.exists() and where == DEFAULT_STUDY:
        here = suite.current()
        todo = (f"write it with `imubio generate --out {here.data}`" if here.writable else
                "this is the installed package's copy of the suite, which holds no twin: write a suite "
                "of your own with `imubio init DIR` (notebooks and the twin) and work there")
        raise StudyError(f"no study given and the default, the twin's {str(where)!r}, is missing; {todo}, or "
                         "set IMUBIO_STUDY to your study's TOML file (docs/package.md)")
    if not where.exists() and path is None:  # named by the environment
        default = f", or unset it to use {DEFAULT_STUDY}" if DEFAULT_STUDY.is_file() else ""
        raise StudyError(
            f"study file {str(where)!r} (IMUBIO_STUDY) does not exist; set IMUBIO_STUDY to your study's "
            f"TOML file (README, 'Using your own data'){default}")
    if not where.exists():
        near = sorted(p.name for p in where.parent.glob("*.toml")) if where.parent.is_dir() else []
        holds = (f"; {where.parent} holds {', '.join(near[:8])}" if near else
                 f"; {where.parent} holds no .toml file" if where.parent.is_dir() else
                 f"; its folder {where.parent} does not exist either")
        raise StudyError(f"study file {str(where)!r} does not exist{holds}; check the path")
    try:  # utf-8-sig: editors on some systems start the file with a byte-order mark
        doc = tomllib.loads(where.read_text(encoding="utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise StudyError(f"study file {str(where)!r} is not valid TOML: {err}") from None
    _Reader(doc, where).refuse_unknown(doc, "")
    return where, doc


def parse_study(doc: dict, where: Path, sensor: str | None = None) -> Study:
    """The :class:`Study` a parsed study document describes (``where``: its file, for messages
    and relative paths; ``sensor``: the sensor's name in a study listing several)."""
    try:
        return _parse_study(_Reader(doc, where), sensor)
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


def _parse_study(reader: _Reader, sensor: str | None) -> Study:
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
    optical = _optical(reader, optical_t, kind)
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
                          cluster=cluster, kind=kind, landmarks=_landmarks(reader, seg, kind),
                          com_fraction=com_fraction,
                          opensim_body=reader.get(seg, "segment.opensim_body", str, body),
                          exact_axis=_exact_axis(reader, seg, kind))

    imu = _imu(reader, reader.table("imu"))
    filters = reader.table("filters", required=False)
    cutoff = filters.get("marker_cutoff_hz")
    if cutoff is not None and (not _is_number(cutoff) or cutoff <= 0):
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
              reader.recordings(reader.table(trials_key), trials_key, imu.source, optical.source, optical))
    poses = reader.recordings(poses_t, "poses", imu.source, optical.source, optical) if poses_t else ()
    calibration_file, sections, part_column = _calibration_keys(reader, char_t, sensor_only)
    characterisation = (reader.recordings(char_t, "characterisation", imu.source, None)
                        if char_t and "files" in char_t else ())
    if (sections or part_column) and len(characterisation) != 1:
        raise StudyError(f"{where}: characterisation.sections / part_column describe one recording, "
                         f"but characterisation.files lists {len(characterisation)}; join the "
                         "session into one file, or leave the sections out to find rests and turns")
    noise_t = reader.table("noise", required=False)
    noise = reader.recordings(noise_t, "noise", imu.source, None) if noise_t else ()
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
        turn_angle_deg=_turn_angle(reader, char_t),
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


def sensor_docs(doc: dict, where: Path) -> dict[str, dict]:
    """Each sensor's study document of a study listing several (``[[sensors]]``), by name:
    the shared tables (poses, trials, filters, optical) with the sensor's own on top."""
    reader = _Reader(doc, where)
    sensors = doc["sensors"]
    if not isinstance(sensors, list) or not sensors or not all(isinstance(e, dict) for e in sensors):
        raise StudyError(f"{where}: sensors is {sensors!r}; give each sensor a [[sensors]] table with "
                         "its name, [sensors.segment] and [sensors.imu] (docs/sessions.md)")
    own = [k for k in SENSOR_TABLES if k in doc and k not in ("optical", "alignment", "ground_truth")]
    if own:
        raise StudyError(f"{where}: the study lists [[sensors]], so [{own[0]}] belongs to a sensor: "
                         f"move it into each sensor's table, as [sensors.{own[0]}] after its [[sensors]]")
    shared = {k: v for k, v in doc.items() if k not in ("sensors", "joints")}
    out: dict[str, dict] = {}
    for i, entry in enumerate(sensors, 1):
        name = entry.get("name")
        if not isinstance(name, str) or not _SENSOR_NAME.match(name) or name in _RESERVED_SENSOR_NAMES:
            raise StudyError(f"{where}: sensor {i} of [[sensors]] has name = {name!r}; give each sensor "
                             "a name of letters, digits, '_' or '-' (it names the sensor's folder in a "
                             "run, beside figures/, so not 'figures'), e.g. name = \"thigh\"")
        if name in out:
            raise StudyError(f"{where}: two sensors of [[sensors]] are named {name!r}; give each its own")
        try:
            reader.refuse_unknown(entry, "sensors")
        except StudyError as err:
            raise StudyError(str(err).replace(": [sensors]", f": sensor {name!r} ([[sensors]])", 1)) from None
        for key in ("segment", "imu"):
            if key not in entry:
                raise StudyError(f"{where}: sensor {name!r} has no [sensors.{key}] table; each sensor "
                                 "names its segment and its IMU channels (docs/sessions.md)")
        study_name = str(doc.get("name", where.stem))
        out[name] = {**_own_files(shared, name, where), **{k: v for k, v in entry.items() if k != "name"},
                     "name": f"{study_name} · {name}"}
    return out


def _own_files(shared: dict, sensor: str, where: Path) -> dict:
    """The shared sets with each recording's IMU file this sensor's: an entry may name one IMU
    file per sensor, ``imu = { thigh = "rise1_thigh.txt", shank = "rise1_shank.txt" }`` (a vendor
    that writes a file per sensor, as Xsens does)."""
    out = dict(shared)
    for key in ("poses", "sit_to_stand", "trials"):
        table = shared.get(key)
        if not isinstance(table, dict) or not isinstance(table.get("files"), list):
            continue
        files = []
        for entry in table["files"]:
            if isinstance(entry, dict) and isinstance(entry.get("imu"), dict):
                if sensor not in entry["imu"]:
                    raise StudyError(f"{where}: {key}.files entry {entry!r} names IMU files for "
                                     f"{sorted(entry['imu'])} but none for sensor {sensor!r}; add "
                                     f"{sensor} = \"…\" to its imu table")
                entry = {**entry, "imu": entry["imu"][sensor]}
            files.append(entry)
        out[key] = {**table, "files": files}
    return out


def _exact_axis(reader: _Reader, seg: dict, kind: str) -> str | None:
    """``segment.exact_axis``, or the kind's default (Wu et al. 2002); refused for a kind whose
    frame has one definition."""
    from imubio.markers import EXACT_AXES

    if kind not in EXACT_AXIS_DEFAULTS:
        if "exact_axis" in seg:
            raise StudyError(f"{reader.where}: segment.exact_axis is given, but a {kind!r} frame has one "
                             f"definition; only a {' or '.join(map(repr, EXACT_AXIS_DEFAULTS))} frame "
                             "chooses which axis its landmarks fix exactly: remove the key")
        return None
    return reader.choice(seg, "segment.exact_axis", EXACT_AXES, EXACT_AXIS_DEFAULTS[kind])


def _landmarks(reader: _Reader, seg: dict, kind: str) -> dict:
    """Role → label of the anatomical markers of ``kind`` (the thigh's may be top-level keys)."""
    given = reader.get(seg, "segment.landmarks", dict, {})
    roles = LANDMARKS[kind]
    unknown = sorted(set(given) - set(roles))
    if unknown:
        raise StudyError(f"{reader.where}: segment.landmarks has {unknown}, which a {kind!r} frame "
                         f"does not use; it takes {list(roles) or 'none'}"
                         + reader.suggest(unknown[0], roles))
    if kind != "thigh":
        for role in ("proximal", "lateral_distal", "medial_distal"):
            if role in seg:
                raise StudyError(f"{reader.where}: segment.{role} is a thigh landmark, but segment.kind "
                                 f"is {kind!r}; give segment.landmarks = {{{', '.join(roles)}}}")
    out = {}
    for role in roles:
        value = seg.get(role, given.get(role)) if kind == "thigh" else given.get(role)
        if not isinstance(value, str) or not value:
            where_key = f"segment.{role}" if kind == "thigh" else f"segment.landmarks.{role}"
            raise StudyError(f"{reader.where}: {where_key} is missing; a {kind!r} frame is built "
                             f"from the markers {list(roles)} whichever axis it keeps exact "
                             f"(segment.exact_axis): give {where_key} = \"<its label>\" (docs/frames.md)")
        out[role] = value
    return out


def _layout(reader: _Reader, parent: dict, key: str, time_column: str | None) -> TableLayout:
    table = reader.get(parent, f"{key}", dict, {})
    reader.refuse_unknown(table, key)
    # a rate without a time column: time is index / rate (TOML has no null to say "none")
    kw = {"time_column": None if "rate_hz" in table and "time_column" not in table else time_column}
    for k in _LAYOUT_KEYS:
        if k in table:
            kw[k] = table[k]
    try:
        return TableLayout(**kw)
    except (TypeError, ValueError) as err:
        raise StudyError(f"{reader.where}: [{key}] is not a valid table layout: {err}") from None


def _optical(reader: _Reader, table: dict, kind: str) -> OpticalSpec:
    source = reader.choice(table, "optical.source", ("c3d", "markers", "pose_table"),
                           "pose_table" if kind == "rigid_body" else "c3d")
    source = "c3d" if source == "markers" else source  # "markers": C3D, TRC or marker CSV
    if (source == "pose_table") != (kind == "rigid_body"):
        wants = "'rigid_body'" if source == "pose_table" else "a marker-based one"
        raise StudyError(f"{reader.where}: optical.source = {source!r} goes with segment.kind "
                         f"{wants}, but segment.kind is {kind!r}")
    if source == "c3d":
        # position_unit and layout also describe a marker CSV (markers_csv = ...)
        for key in ("quat_columns", "position_columns", "scalar_last", "rate_attribute"):
            if key in table:
                raise StudyError(f"{reader.where}: optical.{key} describes a pose table, but "
                                 "optical.source is 'c3d' (markers)")
        # A marker CSV (markers_csv = ... in a recording) is laid out as [optical.layout] says.
        return OpticalSpec(source, position_unit=reader.choice(table, "optical.position_unit",
                                                               ("m", "cm", "mm"), "mm"),
                           layout=_layout(reader, table, "optical.layout", "time_s"))
    # A CSV pose table names its columns; an HDF5 file names one (N, 4) and one (N, 3) dataset.
    one = len(reader.get(table, "optical.quat_columns", list)) == 1
    quat = reader.names(table, "optical.quat_columns", 1 if one else 4,
                        "four column names (w, x, y, z), or one HDF5 dataset of shape (N, 4)")
    pos = reader.names(table, "optical.position_columns", 1 if one else 3,
                       "three column names (x, y, z), or one HDF5 dataset of shape (N, 3)")
    return OpticalSpec(source, quat, pos,
                       reader.choice(table, "optical.position_unit", ("m", "mm"), "m"),
                       reader.get(table, "optical.scalar_last", bool, False),
                       _layout(reader, table, "optical.layout", "time_s"),
                       reader.get(table, "optical.rate_attribute", str, None))


def _imu(reader: _Reader, table: dict) -> ImuSpec:
    from imubio.files.vendor_files import VENDORS

    source = reader.choice(table, "imu.source", ("c3d", "csv", "hdf5", *VENDORS), "c3d")
    if source in VENDORS:
        return _vendor_imu(reader, table, VENDORS[source])
    for key in ("device", "rate_hz"):
        if key in table:
            raise StudyError(f"{reader.where}: imu.{key} is for a vendor's file (imu.source one of "
                             f"{', '.join(VENDORS)}), but imu.source is {source!r}")
    shorthand = reader.choice(table, "imu.units", ("V", "SI"), None)
    default_a = {"V": "V", "SI": "m/s^2", None: "V"}[shorthand]
    default_g = {"V": "V", "SI": "rad/s", None: "V"}[shorthand]
    if shorthand is not None and ("accel_units" in table or "gyro_units" in table):
        raise StudyError(f"{reader.where}: give imu.units (both channels) or imu.accel_units and "
                         "imu.gyro_units, not both")
    accel_units = reader.choice(table, "imu.accel_units", tuple(ACCEL_UNITS), default_a)
    gyro_units = reader.choice(table, "imu.gyro_units", tuple(GYRO_UNITS), default_g)
    count = 1 if source == "hdf5" else 3
    what = ("one HDF5 dataset of shape (N, 3)" if source == "hdf5"
            else "three channel labels, for the sensor's x, y and z axes")
    if source != "csv" and ("layout" in table or "csv_time_column" in table):
        raise StudyError(f"{reader.where}: imu.layout / imu.csv_time_column describe a CSV file, but "
                         f"imu.source is {source!r}")
    time_column = reader.get(table, "imu.csv_time_column", str, "time_s")
    (accel_scale, accel_rails), (gyro_scale, gyro_rails) = (
        _counts_scale(reader, table, "accel", accel_units, "g", STANDARD_GRAVITY),
        _counts_scale(reader, table, "gyro", gyro_units, "dps", np.pi / 180.0))
    return ImuSpec(
        source=source,
        accel_channels=reader.names(table, "imu.accel_channels", count, what),
        gyro_channels=reader.names(table, "imu.gyro_channels", count, what),
        accel_model=reader.get(table, "imu.accel_model", str, "ADXL203"),
        gyro_model=reader.get(table, "imu.gyro_model", str, "ADXRS150"),
        models_named=("accel_model" in table, "gyro_model" in table),
        accel_units=accel_units, gyro_units=gyro_units,
        lever_arm_B=reader.numbers(table, "imu.lever_arm_B", 3,
                                   "three numbers in metres (sensor → segment COM, in B)"),
        layout=_layout(reader, table, "imu.layout", time_column),
        rate_attribute=reader.get(table, "imu.rate_attribute", str, "sampling_rate"),
        accel_rails=reader.rails(table, "imu.accel_rails") or accel_rails,
        gyro_rails=reader.rails(table, "imu.gyro_rails") or gyro_rails,
        accel_counts_per_si=accel_scale, gyro_counts_per_si=gyro_scale,
        sensor_id=reader.get(table, "imu.sensor_id", str, None),
        **_clock(reader, table, source, "optical"))


def _clock(reader: _Reader, table: dict, source: str, default: str) -> dict:
    """``clock`` and ``time_offset_s``: whose clock the IMU's times are on."""
    clock = reader.choice(table, "imu.clock", ("optical", "own"), default)
    offset = table.get("time_offset_s")
    if offset is not None and (not _is_number(offset) or not np.isfinite(offset)):
        raise StudyError(f"{reader.where}: imu.time_offset_s is {offset!r}; expected the IMU clock minus "
                         "the optical clock in seconds (a number, may be negative)")
    if source == "c3d" and clock == "own":
        raise StudyError(f"{reader.where}: imu.clock = \"own\", but the IMU is in the C3D file's analog "
                         "channels, which share the markers' clock; leave imu.clock out")
    if offset is not None and "clock" in table and clock == "optical":
        raise StudyError(f"{reader.where}: imu.time_offset_s is given with imu.clock = \"optical\"; an "
                         "offset means the IMU has its own clock: leave imu.clock out or set it to \"own\"")
    sync = reader.get(table, "imu.sync_column", str, None), reader.get(table, "imu.optical_sync", str, None)
    if (sync[0] is None) != (sync[1] is None):
        given, missing = ("sync_column", "optical_sync") if sync[0] else ("optical_sync", "sync_column")
        raise StudyError(f"{reader.where}: imu.{given} is given without imu.{missing}; a sync pulse is found in "
                         "both systems: the IMU file's column (sync_column) and the C3D's analog channel "
                         "(optical_sync)")
    if sync[0] is not None and (source in ("c3d", "hdf5", "apdm") or offset is not None):
        why = ("imu.time_offset_s gives the offset already" if offset is not None
               else f"imu.source {source!r} keeps no sync column imubio reads")
        raise StudyError(f"{reader.where}: imu.sync_column does not apply: {why}")
    own = offset is not None or sync[0] is not None
    return {"clock": "own" if own else clock, "time_offset_s": None if offset is None else float(offset),
            "sync_column": sync[0], "optical_sync": sync[1]}


def _vendor_imu(reader: _Reader, table: dict, vendor) -> ImuSpec:
    """``[imu]`` for a vendor's file: the layout, channels and units are the vendor's unless given."""
    for key in ("layout", "csv_time_column", "rate_attribute", "units") + tuple(
            k for k in table if k.endswith(("_counts_per_g", "_counts_per_dps", "_bits", "_range_g", "_range_dps"))):
        if key in table:
            raise StudyError(f"{reader.where}: imu.{key} does not apply to imu.source = {vendor.name!r}: "
                             f"imubio knows the layout of a {vendor.label} and reads it in SI; for a file "
                             "laid out otherwise use source = \"csv\" with an [imu.layout]")
    accel_units = reader.choice(table, "imu.accel_units", ("m/s^2", "g"), None)
    gyro_units = reader.choice(table, "imu.gyro_units", ("rad/s", "deg/s"), None)
    names = {}
    for what, default in (("accel", vendor.accel), ("gyro", vendor.gyro)):
        names[what] = (reader.names(table, f"imu.{what}_channels", 3, "three column names, x, y, z")
                       if f"{what}_channels" in table and vendor.kind != "hdf5" else default)
        if vendor.kind == "hdf5" and f"{what}_channels" in table:
            raise StudyError(f"{reader.where}: imu.{what}_channels does not apply to an APDM file (its datasets "
                             "are /Sensors/<id>/Accelerometer and Gyroscope); pick the sensor with imu.device")
    rate = table.get("rate_hz")
    return ImuSpec(
        source=vendor.name, accel_channels=names["accel"], gyro_channels=names["gyro"],
        accel_model=reader.get(table, "imu.accel_model", str, "ADXL203"),
        gyro_model=reader.get(table, "imu.gyro_model", str, "ADXRS150"),
        models_named=("accel_model" in table, "gyro_model" in table),
        accel_units="m/s^2", gyro_units="rad/s",
        lever_arm_B=reader.numbers(table, "imu.lever_arm_B", 3,
                                   "three numbers in metres (sensor → segment COM, in B)"),
        accel_rails=reader.rails(table, "imu.accel_rails"),
        gyro_rails=reader.rails(table, "imu.gyro_rails"),
        sensor_id=reader.get(table, "imu.sensor_id", str, None),
        device=reader.get(table, "imu.device", str, None),
        file_units=(accel_units, gyro_units),
        rate_hz=None if rate is None else reader.positive(table, "imu.rate_hz", 1.0),
        **_clock(reader, table, vendor.name, "own"))


def _counts_scale(reader: _Reader, table: dict, what: str, units: str, per: str, si_per: float
                  ) -> tuple[float | None, tuple[float, float] | None]:
    """Nominal counts per SI unit of a channel in counts, and its rails from the bit depth.

    ``{what}_counts_per_{per}`` directly (e.g. 2048 counts per g, 16.4 per °/s), or
    ``{what}_range_{per}`` (± full scale) with ``{what}_bits``: 2^(bits−1) counts per full
    scale. Only to recognise poses and turns; the characterisation gives the true scale.
    """
    keys = (f"{what}_counts_per_{per}", f"{what}_range_{per}", f"{what}_bits")
    given = [k for k in keys if k in table]
    if units != "counts":
        if given:
            raise StudyError(f"{reader.where}: imu.{given[0]} is the nominal scale of a channel in "
                             f"counts, but imu.{what}_units is {units!r}; set imu.{what}_units = "
                             "\"counts\" or leave it out")
        return None, None
    per_unit = reader.positive(table, f"imu.{keys[0]}", 0.0, allow_zero=True) or None
    full = reader.positive(table, f"imu.{keys[1]}", 0.0, allow_zero=True) or None
    bits = table.get(keys[2])
    if bits is not None and (not isinstance(bits, int) or isinstance(bits, bool) or not 2 <= bits <= 32):
        raise StudyError(f"{reader.where}: imu.{keys[2]} is {bits!r}; expected the converter's bit "
                         "depth, a whole number such as 16")
    rails = None if bits is None else (-(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1)
    if per_unit is None and full is not None and bits is not None:
        per_unit = 2.0 ** (bits - 1) / full
    if per_unit is None:
        raise StudyError(f"{reader.where}: imu.{what}_units is \"counts\", so imu.{keys[0]} (the "
                         f"nominal counts per {'g' if per == 'g' else '°/s'}, e.g. from the datasheet) "
                         f"or imu.{keys[1]} with imu.{keys[2]} is needed to recognise the poses and "
                         "turns; the characterisation then measures the true scale")
    return per_unit / si_per, rails


def _turn_angle(reader, table: dict) -> float:
    """``characterisation.turn_angle_deg``: the angle of each turn, positive (each turn's sense read
    from the gyro) or negative (every turn clockwise about its sensor axis: imucal's ``expected_angle``)."""
    value = table.get("turn_angle_deg", 360.0)
    if not _is_number(value) or not np.isfinite(value) or not 90.0 <= abs(value) <= 3600.0:
        raise StudyError(f"{reader.where}: characterisation.turn_angle_deg is {value!r}; expected the signed "
                         "angle of each turn in degrees, 90 to 3600 either way (360 for a full turn, its "
                         "sense read from the gyro; −360 for a full clockwise turn seen from the sensor "
                         "axis's tip, as imucal's expected_angle)")
    return float(value)


def _calibration_keys(reader: _Reader, table: dict, sensor_only: bool
                      ) -> tuple[Path | None, Path | None, str | None]:
    """``characterisation.calibration`` (a file instead of a set), ``sections``, ``part_column``."""
    cal = reader.get(table, "characterisation.calibration", str, None)
    sections = reader.get(table, "characterisation.sections", str, None)
    part = reader.get(table, "characterisation.part_column", str, None)
    if cal is not None and ("files" in table or sections or part):
        raise StudyError(f"{reader.where}: characterisation.calibration names a calibration file, "
                         "which replaces the characterisation set: give either calibration or "
                         "files (with sections / part_column), not both")
    if cal is None and table and "files" not in table:
        raise StudyError(f"{reader.where}: the [characterisation] table needs files = [...] (the "
                         "static set) or calibration = \"...json\" (a calibration file written "
                         "by an earlier characterisation, imubio's or imucal's)")
    if sections and part:
        raise StudyError(f"{reader.where}: characterisation.sections (a section list file) and "
                         "part_column (a column of section labels) both cut the session; give one")
    if sensor_only and cal is not None:
        raise StudyError(f"{reader.where}: a study of the sensor alone characterises it from files; "
                         "characterisation.calibration reuses one in a study with trials")
    return (None if cal is None else reader.existing(cal, "characterisation.calibration"),
            None if sections is None else reader.existing(sections, "characterisation.sections"),
            part)


def _is_number(value) -> bool:
    """A TOML integer or float (TOML booleans are Python bools, which are not numbers here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Reader:
    """Typed access to a parsed study with messages that name the key and the file."""

    def __init__(self, doc: dict, where: Path):
        self.doc, self.where = doc, where

    def suggest(self, key: str, valid) -> str:
        """``"; did you mean 'x'?"`` for the nearest valid key, or where else the key belongs."""
        close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.6)
        if close:
            return f"; did you mean {close[0]!r}?"
        homes = [t for t, keys in KEYS.items() if key in keys and t]
        return f"; {key!r} belongs in [{homes[0]}]" if homes else ""

    def refuse_unknown(self, table: dict, name: str) -> None:
        """Raise when ``table`` holds a key :data:`KEYS` does not list for it."""
        valid = KEYS[name]
        for key in table:
            if key not in valid:
                where = f"[{name}]" if name else "the top level"
                raise StudyError(f"{self.where}: {where} has an unknown key {key!r}"
                                 f"{self.suggest(key, valid)} ({where} takes {', '.join(valid)})")

    def table(self, key: str, required: bool = True) -> dict:
        value = self.doc.get(key)
        if value is None and not required:
            return {}
        if not isinstance(value, dict):
            got = "missing" if value is None else f"{value!r}, not a table"
            raise StudyError(f"{self.where}: the [{key}] table is {got}; see data/study.toml "
                             "for a complete example")
        self.refuse_unknown(value, key)
        return value

    def get(self, table: dict, dotted: str, kind, default=...):
        key = dotted.rsplit(".", 1)[-1]
        if key not in table:
            if default is ...:
                raise StudyError(f"{self.where}: {dotted} is missing")
            return default
        value = table[key]
        if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise StudyError(f"{self.where}: {dotted} is {value!r}; expected {names}")
        return value

    def choice(self, table: dict, dotted: str, options: tuple, default):
        """An optional string that must be one of ``options``."""
        value = self.get(table, dotted, str, default)
        if value is not None and value not in options:
            raise StudyError(f"{self.where}: {dotted} is {value!r}; it must be one of "
                             f"{', '.join(repr(o) for o in options)}"
                             + self.suggest(value, options))
        return value

    def names(self, table: dict, dotted: str, count: int, expected: str) -> tuple[str, ...]:
        value = self.get(table, dotted, list)
        if len(value) != count or not all(isinstance(v, str) and v for v in value):
            raise StudyError(f"{self.where}: {dotted} is {value!r}; expected {expected}")
        if len(set(value)) != len(value):
            raise StudyError(f"{self.where}: {dotted} names a channel twice ({value}); each axis "
                             "needs its own channel")
        return tuple(value)

    def numbers(self, table: dict, dotted: str, count: int, expected: str) -> np.ndarray | None:
        """An optional list of ``count`` finite numbers, or None when the key is absent."""
        key = dotted.rsplit(".", 1)[-1]
        if key not in table:
            return None
        value = table[key]
        if (not isinstance(value, list) or len(value) != count
                or not all(_is_number(v) for v in value) or not np.all(np.isfinite(value))):
            raise StudyError(f"{self.where}: {dotted} is {value!r}; expected {expected}")
        return np.asarray(value, dtype=float)

    def positive(self, table: dict, dotted: str, default: float, allow_zero: bool = False) -> float:
        """An optional number > 0 (or ≥ 0), with the key named when it is not."""
        key = dotted.rsplit(".", 1)[-1]
        value = table.get(key, default)
        if not _is_number(value) or not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
            bound = "≥ 0" if allow_zero else "> 0"
            raise StudyError(f"{self.where}: {dotted} is {value!r}; expected a number {bound}")
        return float(value)

    def rails(self, table: dict, dotted: str) -> tuple[float, float] | None:
        """Optional output limits (low, high) of a sensor, in the study's IMU units."""
        pair = self.numbers(table, dotted, 2, "two numbers (low, high): where the output clips")
        if pair is None:
            return None
        if not pair[0] < pair[1]:
            raise StudyError(f"{self.where}: {dotted} is {list(pair)}; low must be below high")
        return float(pair[0]), float(pair[1])

    def existing(self, relative: str, what: str) -> Path:
        path = (self.where.parent / relative).resolve()
        if not path.exists():
            raise StudyError(f"{self.where}: {what} names {relative!r}, which does not exist "
                             f"(looked for {path})")
        return path

    def recordings(self, table: dict, key: str, imu_source: str, optical_source: str | None,  # noqa: C901 (each file kind of an entry)
                   optical: OpticalSpec | None = None) -> tuple[Recording, ...]:
        """The recordings of one set; ``optical_source`` None: the set needs no optical data.

        Each entry is a file name or a table ``{ c3d = ..., csv = ..., hdf5 = ...,
        pose = ..., name = ... }``. Names are the files' stems, or, where two files of the
        set share a stem (``day1/sts.c3d``, ``day2/sts.c3d``), their paths within the study
        (``day1_sts``); a file listed twice is refused.
        """
        files = self.get(table, f"{key}.files", list)
        imu_source = imu_source if imu_source in ("c3d", "csv", "hdf5") else "imu"  # a vendor's file: imu = ...
        marker_layout = optical.layout if optical is not None and optical.source == "c3d" else None
        marker_unit = optical.position_unit if optical is not None else "mm"
        if not files:
            raise StudyError(f"{self.where}: {key}.files is empty")
        entries = []
        for entry in files:
            if isinstance(entry, str):
                suffix = Path(entry).suffix.lower()
                kind = {".c3d": "c3d", ".trc": "trc", ".h5": "hdf5", ".hdf5": "hdf5"}.get(suffix, "csv")
                kind = "imu" if imu_source == "imu" and kind in ("csv", "hdf5") else kind
                entry = {kind: entry}
            if not isinstance(entry, dict) or not entry or not set(entry) <= set(_RECORDING_KEYS):
                raise StudyError(f"{self.where}: {key}.files has {entry!r}; each entry is a file name "
                                 f"or a table with the keys {', '.join(_RECORDING_KEYS)}")
            paths = {k: self.existing(str(v), f"{key}.files") for k, v in entry.items() if k != "name"}
            given_markers = [k for k in MARKER_FILE_KEYS if k in paths and k != imu_source]
            if len(given_markers) > 1:
                raise StudyError(f"{self.where}: {key}.files entry {entry!r} names {given_markers} for "
                                 "the markers; give one marker file per recording")
            needs = [imu_source]
            if optical_source is not None:
                needs.append({"c3d": "c3d", "pose_table": "pose"}[optical_source])
            for need in needs:
                if need == "c3d" and need != imu_source and given_markers:
                    continue  # the markers from a TRC or marker CSV instead of a C3D file
                if need not in paths:
                    why = ("the IMU" if need == imu_source else "the optical data")
                    raise StudyError(f"{self.where}: {key}.files entry {entry!r} names no {need} file "
                                     f"for {why} (imu.source = {imu_source!r}, optical.source = "
                                     f"{optical_source!r})")
            entries.append((entry, paths))
        firsts = [next(iter(p.values())) for _, p in entries]
        seen = {}
        for i, (_, paths) in enumerate(entries):
            for role, path in paths.items():  # each file belongs to one recording (a pose table too)
                if seen.get(path, i) != i:
                    raise StudyError(f"{self.where}: {key}.files lists {path.name} twice (as the "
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
                    rel = os.path.relpath(first.with_suffix(""), self.where.parent.resolve())
                    name = rel.replace(os.sep, "_").replace("..", "up")
            out.append(Recording(name=str(name), c3d=paths.get("c3d"), csv=paths.get("csv"),
                                 hdf5=paths.get("hdf5"), pose=paths.get("pose"), trc=paths.get("trc"),
                                 markers_csv=paths.get("markers_csv"), imu=paths.get("imu"),
                                 marker_layout=marker_layout,
                                 marker_unit=marker_unit))
        names = [r.name for r in out]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise StudyError(f"{self.where}: {key}.files gives two recordings the name(s) {twice}; "
                             "give each a unique name = ...")
        return tuple(out)
