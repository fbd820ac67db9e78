"""A lab session: several sensors on several segments in one study file, and the joints between them.

A study file may list its sensors (``[[sensors]]``), each with its ``name``, its own
``[sensors.segment]`` (the segment and its markers), ``[sensors.imu]`` (channels, units,
model, rails, lever arm), ``[sensors.characterisation]`` or a calibration file,
``[sensors.noise]``, and optionally its own ``[sensors.alignment]``, ``[sensors.optical]``
and ``ground_truth``. The static poses, the trials and the filters are the session's:
shared by every sensor (each sensor is characterised, aligned and synchronised on its
own, on the same recordings). ``[[joints]]`` names the joints to compare, each joining a
proximal and a distal sensor's segment (:data:`imubio.joints.JOINTS`: the knee joins a
thigh and a shank). A study file without ``[[sensors]]`` is a session of one sensor,
read as it always was. docs/sessions.md walks through one.

This module only reads and checks; each sensor's study is a :class:`imubio.study.Study`
(with its ``sensor`` name), run through its chain as any other.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from imubio.errors import StudyError
from imubio.joints import JOINTS
from imubio.study.locate import read_study_file
from imubio.study.parse import parse_study
from imubio.study.records import Study
from imubio.study.sensors import sensor_docs

__all__ = ["JointSpec", "Session", "load_session"]


@dataclass(frozen=True)
class JointSpec:
    """One joint of a session: its name (e.g. ``"right knee"``), kind (:data:`imubio.joints.JOINTS`)
    and the names of its proximal and distal sensors."""

    name: str
    joint: str
    proximal: str
    distal: str


@dataclass(frozen=True)
class Session:
    """A parsed session: each sensor's study by name (in the file's order) and the joints.

    ``listed`` is True when the file lists ``[[sensors]]``; a study of one sensor without
    the list is a session of that one sensor (``listed`` False), whose run is laid out as
    it always was.
    """

    path: Path
    name: str
    studies: dict[str, Study]
    joints: tuple[JointSpec, ...] = ()
    listed: bool = False

    @property
    def sensors(self) -> tuple[str, ...]:
        return tuple(self.studies)

    def study(self, sensor: str) -> Study:
        """The study of ``sensor`` (a :class:`StudyError` lists the sensors when there is none)."""
        if sensor not in self.studies:
            raise StudyError(f"{self.path}: no sensor {sensor!r}; it lists {', '.join(self.studies)}")
        return self.studies[sensor]


def load_session(path: str | os.PathLike | None = None) -> Session:
    """Read and validate a study file as a session (module notes).

    Raises
    ------
    StudyError
        As :func:`imubio.study.load_study`, the message naming the sensor whose tables
        are wrong; a joint names a sensor the session does not list, joins segments of
        other kinds than its own or of two sides, or is listed twice.

    Examples
    --------
    >>> session = load_session("data/knee/study_knee.toml")
    >>> session.sensors, [(j.name, j.proximal, j.distal) for j in session.joints]
    (('thigh', 'shank'), [('right knee', 'thigh', 'shank')])
    >>> load_session().sensors, load_session().listed
    (('right thigh',), False)
    """
    where, doc = read_study_file(path)
    if "sensors" not in doc:
        if "joints" in doc:
            raise StudyError(f"{where}: [[joints]] join the segments of two sensors, and the study "
                             "lists no [[sensors]]; list each sensor with its segment and IMU "
                             "(docs/sessions.md)")
        study = parse_study(doc, where)
        return Session(where, study.name, {study.sensor_name: study})
    studies = {name: parse_study(d, where, sensor=name) for name, d in sensor_docs(doc, where).items()}
    if any(s.characterisation_only for s in studies.values()):
        raise StudyError(f"{where}: the study lists [[sensors]] but no trials or static poses; several "
                         "sensors share a session's trials. To characterise units alone, write one study "
                         "per unit with [imu] and [characterisation] (docs/calibration.md)")
    return Session(where, str(doc.get("name", where.stem)), studies,
                   _joints(doc.get("joints", []), where, studies), listed=True)


def _joints(entries, where: Path, studies: dict[str, Study]) -> tuple[JointSpec, ...]:
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise StudyError(f"{where}: joints is {entries!r}; give each joint a [[joints]] table with "
                         "joint = \"knee\", proximal = \"<sensor>\" and distal = \"<sensor>\"")
    out: list[JointSpec] = []
    for i, entry in enumerate(entries, 1):
        unknown = sorted(set(entry) - {"name", "joint", "proximal", "distal"})
        if unknown:
            raise StudyError(f"{where}: joint {i} of [[joints]] has the unknown key {unknown[0]!r} "
                             "(a joint takes name, joint, proximal and distal)")
        kind = entry.get("joint")
        if kind not in JOINTS:
            raise StudyError(f"{where}: joint {i} of [[joints]] has joint = {kind!r}; it must be one of "
                             f"{', '.join(repr(j) for j in JOINTS)}")
        (want_p, want_d), _ = JOINTS[kind]
        ends = {}
        for end, want in (("proximal", want_p), ("distal", want_d)):
            sensor = entry.get(end)
            if sensor not in studies:
                raise StudyError(f"{where}: the {kind} of [[joints]] names {end} = {sensor!r}, which is "
                                 f"not one of the sensors ({', '.join(studies)})")
            seg = studies[sensor].segment
            if seg.kind != want:
                raise StudyError(f"{where}: the {kind} joins a {want_p} (proximal) and a {want_d} "
                                 f"(distal), but sensor {sensor!r} is on a {seg.kind!r} segment "
                                 f"({seg.name}); name the sensor on the {want} as {end}")
            ends[end] = seg
        if ends["proximal"].side != ends["distal"].side:
            p, d = entry["proximal"], entry["distal"]
            raise StudyError(f"{where}: the {kind} of [[joints]] joins a {ends['proximal'].side} and a "
                             f"{ends['distal'].side} segment (sensor {p!r}: {ends['proximal'].name}, "
                             f"{ends['proximal'].side}; sensor {d!r}: {ends['distal'].name}, {ends['distal'].side}); "
                             "a joint joins two segments of one side: correct [sensors.segment] side of the "
                             "wrong one, or join the sensors of one leg")
        name = entry.get("name", f"{ends['proximal'].side} {kind}")
        if not isinstance(name, str) or not name or name in {j.name for j in out}:
            raise StudyError(f"{where}: joint {i} of [[joints]] has the name {name!r}, empty or "
                             "already taken; give each joint its own name")
        out.append(JointSpec(name, kind, entry["proximal"], entry["distal"]))
    return tuple(out)
