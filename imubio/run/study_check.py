"""``imubio check STUDY``: a study loaded and its recordings read, without running a notebook.

What ``imubio run`` would meet first, in seconds: the keys (the study reader), the files, the
labels the study names (markers and IMU channels), the units (1 g at rest), the markers' length
unit, each IMU clock brought onto the optical one. Every recording is tried, so one report
names every problem, each as the run would word it; nothing is written.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from imubio.chains import checks
from imubio.chains.clocks import offset_for
from imubio.errors import ImubioError, LabelError
from imubio.study.recordings import load_imu, load_markers
from imubio.study.session import load_session
from imubio.units import STANDARD_GRAVITY

__all__ = ["check_study"]

_SETS = ("characterisation", "noise", "poses", "sit_to_stand", "trials")


def check_study(path: str | os.PathLike) -> tuple[bool, list[str]]:
    """``(every check passed, report lines)``; a study that does not load is one failed line.

    Examples
    --------
    >>> ok, lines = check_study("data/study.toml")
    >>> ok, lines[-1]
    (True, 'imubio check: no problem found; run it: imubio run data/study.toml --out DIR')
    """

    try:
        session = load_session(path)
    except ImubioError as err:
        return False, [f"study file: {err}", "imubio check: 1 problem"]
    lines, problems = [f"study {session.name!r} ({path})"], []
    for sensor, study in session.studies.items():
        where = f"sensor {sensor!r}: " if session.listed else ""
        lines.append(f"{where}segment {study.segment.kind} ({study.segment.side}), IMU from {study.imu.source}, "
                     f"clock {study.imu.clock}")
        for label, check in (("the recording lists", _lists), ("the segment's labels", _labels)):
            try:
                check(study)
            except ImubioError as err:
                problems.append(f"{where}{label}: {err}")
        for kind in _SETS:
            if kind == "trials" and tuple(study.trials) == tuple(study.sit_to_stand):
                continue  # the same recordings under their other name
            for rec in getattr(study, kind, ()):
                try:
                    lines.append(f"{where}{kind} {rec.name}: " + _recording(study, kind, rec))
                except ImubioError as err:
                    problems.append(f"{where}{kind} {rec.name}: {err}")
    lines += [f"PROBLEM {p}" for p in problems]
    lines.append(f"imubio check: {len(problems)} problem(s)" if problems else
                 f"imubio check: no problem found; run it: imubio run {path} --out DIR")
    return not problems, lines


def _lists(study) -> None:

    checks.recording_lists(study)


def _labels(study) -> None:

    if study.segment.kind != "rigid_body" and (study.poses or study.sit_to_stand or study.trials):
        checks.segment_labels(study)


def _recording(study, kind: str, rec) -> str:
    """One recording read as the chain reads it; a line of what was found."""

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sig = load_imu(study.imu, rec)
        parts = [f"IMU {len(sig.time)} samples at {sig.fs:.6g} Hz ({(sig.time[-1] - sig.time[0]):.4g} s)"]
        if study.imu.accel_units not in ("V", "counts"):
            parts.append(f"median |f| {np.median(np.linalg.norm(sig.accel_raw, axis=1)) / STANDARD_GRAVITY:.3g} g")
        if kind not in ("characterisation", "noise") and rec.markers_file is not None:
            trial = load_markers(rec)
            missing = [lab for lab in study.segment.cluster if lab not in trial.point_labels]
            if missing:
                raise LabelError(f"marker(s) {missing} of segment.cluster are not in {rec.markers_file.name}; "
                                  f"it has {', '.join(trial.point_labels)}")
            parts.append(f"markers {trial.n_frames} frames at {trial.point_rate:g} Hz")
            if study.imu.clock == "own":
                parts.append(offset_for(study, rec, sig).how)
    parts += [f"warning: {w.message}" for w in caught]
    return "; ".join(parts)
