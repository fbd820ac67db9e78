"""Study files: which recordings make up a study and how to read them (:func:`load_study`).

The package's modules, one job each:

* :mod:`~imubio.study.study_schema`: every key a study file may hold, with what it means
  (:data:`KEYS`; ``docs/study_keys.md`` is written from it);
* :mod:`~imubio.study.records`: what a study is read into (:class:`Study`, :class:`Recording`,
  :class:`SegmentSpec`, :class:`OpticalSpec`, :class:`ImuSpec`);
* :mod:`~imubio.study.locate`: which file to read (``IMUBIO_STUDY``, the suite's default) and its TOML;
* :mod:`~imubio.study.reader`: typed access to the parsed file, with messages that name the key;
* :mod:`~imubio.study.tables`, :mod:`~imubio.study.sets`: each table into its record, each set's
  ``files`` into its recordings;
* :mod:`~imubio.study.parse`: the whole file into a :class:`Study` (:func:`load_study`);
* :mod:`~imubio.study.sensors`, :mod:`~imubio.study.session`: a session of several sensors
  (``[[sensors]]``, each sensor's study) and the joints between them (:func:`load_session`);
* :mod:`~imubio.study.recordings`, :mod:`~imubio.study.inspect_files`: a study's recordings
  read as the chains need them; ``imubio inspect FILE``.
"""

from imubio.study.locate import DEFAULT_STUDY, PROJECT_ROOT, read_study_file, study_path
from imubio.study.parse import load_study, parse_study
from imubio.study.records import (
    EXACT_AXIS_DEFAULTS,
    LANDMARKS,
    MARKER_FILE_KEYS,
    OPENSIM_BODIES,
    STATIC_POSE_KINDS,
    ImuSpec,
    OpticalSpec,
    Recording,
    SegmentSpec,
    Study,
)
from imubio.study.sensors import SENSOR_ENV, SENSOR_TABLES, sensor_docs
from imubio.study.study_schema import KEYS
from imubio.study.truth import TwinTruth

__all__ = ["DEFAULT_STUDY", "EXACT_AXIS_DEFAULTS", "KEYS", "LANDMARKS", "MARKER_FILE_KEYS", "OPENSIM_BODIES",
           "PROJECT_ROOT", "SENSOR_ENV", "SENSOR_TABLES", "STATIC_POSE_KINDS", "ImuSpec", "JointSpec",
           "OpticalSpec", "Recording", "SegmentSpec", "Session", "Study", "TwinTruth", "load_session", "load_study",
           "parse_study", "read_study_file", "sensor_docs", "study_path"]

# the session's names, imported on first use: its joints (imubio.joints) bring scipy (~0.8 s),
# which reading a study of one sensor does not need
_SESSION_NAMES = ("JointSpec", "Session", "load_session")


def __getattr__(name: str):
    if name in _SESSION_NAMES:
        from imubio.study import session

        return getattr(session, name)
    raise AttributeError(f"module 'imubio.study' has no attribute {name!r}")
