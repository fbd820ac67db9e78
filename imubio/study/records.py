"""What a study is: the records a study file is read into (:func:`imubio.study.load_study`).

:class:`Study` holds one sensor's study: its :class:`SegmentSpec` (how the optical system gives
the segment frame B), :class:`OpticalSpec`, :class:`ImuSpec` (where the IMU's signals are, in
what units) and each measurement set's :class:`Recording` (the files of one recording), all
paths resolved. The keys of the file they come from, with what each means, are
:mod:`imubio.study.study_schema`'s; here are the values, checked, with their defaults.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imubio.errors import StudyError
from imubio.files.tables import TableLayout
from imubio.study.truth import TwinTruth
from imubio.units import RAW_UNITS

__all__ = ["EXACT_AXIS_DEFAULTS", "LANDMARKS", "MARKER_FILE_KEYS", "OPENSIM_BODIES", "STATIC_POSE_KINDS",
           "ImuSpec", "OpticalSpec", "Recording", "SegmentSpec", "Study"]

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
#: The keys of a recording that hold its markers (any one of them; see :mod:`imubio.files.marker_files`).
MARKER_FILE_KEYS = ("c3d", "trc", "markers_csv")
#: Which landmark direction each segment kind's frame keeps exactly unless ``segment.exact_axis``
#: says otherwise (:data:`imubio.markers.EXACT_AXES`): Wu et al. (2002) keep the thigh's long axis
#: and the shank's malleolar line. The other kinds' frames have one definition each.
EXACT_AXIS_DEFAULTS = {"thigh": "long", "shank": "mediolateral"}
#: The OpenSim body a segment kind's sensor is exported on (``segment.opensim_body``), per side.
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
