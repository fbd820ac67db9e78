"""The sensors of a session (``[[sensors]]``): each sensor's own study document.

A study file listing several sensors gives each its ``name`` and its own tables
(:data:`SENSOR_TABLES`: segment, IMU, characterisation, ...); the static poses, the trials and
the filters are shared. :func:`sensor_docs` merges them into one study document per sensor, which
:func:`imubio.study.parse.parse_study` reads as any study of one sensor; the joints between the
sensors, and the session as a whole, are :mod:`imubio.study.session`'s.
"""

from __future__ import annotations

import re
from pathlib import Path

from imubio.errors import StudyError
from imubio.study.reader import StudyReader
from imubio.study.study_schema import KEYS

__all__ = ["SENSOR_ENV", "SENSOR_TABLES", "sensor_docs"]

#: The tables each sensor of a study listing several holds (``[[sensors]]``); the rest (the
#: poses, the trials, the filters) is shared by every sensor.
SENSOR_TABLES = KEYS["sensors"][1:]
#: The environment variable naming whose study :func:`imubio.study.load_study` reads from a study of several sensors.
SENSOR_ENV = "IMUBIO_SENSOR"
_SENSOR_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
#: Names a sensor may not take: a run folder holds them beside the sensors' folders.
_RESERVED_SENSOR_NAMES = ("figures",)


def sensor_docs(doc: dict, where: Path) -> dict[str, dict]:
    """Each sensor's study document of a study listing several (``[[sensors]]``), by name:
    the shared tables (poses, trials, filters, optical) with the sensor's own on top."""
    reader = StudyReader(doc, where)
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
