"""Checks of a study's recordings against what the data themselves can tell.

The chain (``imubio.chains.pipeline``) calls these at the step where each becomes possible, so a
wrong study or odd data raises or warns with a message that says what is wrong and what
to do, instead of ending in a crash deep inside or in a number that is silently wrong:

- the study's lists of recordings: unique trial names, no file listed twice
  (:func:`recording_lists`), and its marker labels (:func:`segment_labels`);
- the IMU's units against its values, and accelerometer and gyro axes that belong together
  (:func:`imu_units`, :func:`turn_axes`; in :mod:`~imubio.chains.imu_checks`);
- the anatomical labels and ``segment.side`` against the anatomy
  (:func:`anatomical_markers`) and against the motion of the trials
  (:func:`anatomy_from_motion`), for each segment kind: in standing every segment's long
  axis points up, and in standing up the thigh extends about its medio-lateral axis z_B,
  which points to the subject's right for both sides (ISB), so ω_z < 0 while the thigh
  rises, and the shank comes back from its lean over the feet about +z_B;
- trials whose data do not move or do not agree as the study's other trials do
  (:func:`dead_channels`, :func:`trial_motion`, :func:`trial_agreement`; the agreement in
  :mod:`~imubio.chains.agreement_checks`).

Every check is importable from here (``checks.<name>``), where it lives or not.

Arrays are time-first; positions in metres in the lab frame G; angles in degrees.
"""

from __future__ import annotations

import warnings
from collections import Counter
from dataclasses import dataclass

import numpy as np

from imubio.chains.agreement_checks import (  # noqa: F401 (the chain and the tests call them as checks.*)
    MAX_RELATIVE_RMSE,
    RMSE_OUTLIER_FACTOR,
    RMSE_OUTLIER_FLOOR_DPS,
    gyro_follows_markers,
    mispaired_trials,
    trial_agreement,
)
from imubio.chains.imu_checks import (  # noqa: F401 (likewise)
    NOISE_RECORD_S,
    NOISE_STILL_DPS,
    dead_channels,
    imu_units,
    noise_record,
    turn_axes,
    turn_units,
)
from imubio.errors import AnatomyWarning, DataQualityWarning, StudyError, number_text
from imubio.study import SegmentSpec

#: A sit-to-stand moves the thigh's long axis by about 80°; a trial under this does not count.
MIN_TRIAL_MOTION_DEG = 20.0
#: A shank leans forward by ~10–20° over the feet in a rise; a trial under this says nothing of its sense.
MIN_SHANK_MOTION_DEG = 6.0
#: When standing (the most upright moment of a trial) the thigh's long axis is within this of up.
UPRIGHT_DEG = 45.0
#: Epicondyle width over thigh length is about 0.25; above this the labels are not a thigh's.
MAX_WIDTH_OVER_LENGTH = 0.6


# ----------------------------------------------------------------- the study's lists
def recording_lists(study) -> None:
    """Refuse duplicate trial names and files listed twice, in every set of the study.

    Results are keyed by name (Fig. 3 files, notebook 04's table), so two recordings of
    one name would overwrite or merge each other.

    Raises
    ------
    StudyError
        Two recordings of one set share a name or a file, or a static pose is also
        listed as a sit-to-stand trial.

    Examples
    --------
    >>> import dataclasses
    >>> from imubio.study import load_study
    >>> study = load_study()
    >>> recording_lists(study)                                   # the twin's study is fine
    >>> twice = dataclasses.replace(study, sit_to_stand=study.sit_to_stand[:1] * 2)
    >>> try:
    ...     recording_lists(twice)
    ... except StudyError as err:
    ...     print(str(err).split(": ", 1)[1][:58])
    sit_to_stand.files lists sts_natural_1.c3d 2 times; list e
    """
    sets = {"characterisation": study.characterisation, "poses": study.poses,
            "sit_to_stand": study.sit_to_stand}
    for key, recs in sets.items():
        for attr in ("c3d", "csv"):
            paths = [getattr(r, attr) for r in recs if getattr(r, attr) is not None]
            twice = [p for p, n in Counter(paths).items() if n > 1]
            if twice:
                raise StudyError(f"{study.path}: {key}.files lists {_rel(study, twice[0])} "
                                 f"{Counter(paths)[twice[0]]} times; list each recording once")
        names = Counter(r.name for r in recs)
        same = [n for n, k in names.items() if k > 1]
        if same:
            files = [_rel(study, r.c3d or r.csv) for r in recs if r.name == same[0]]
            raise StudyError(
                f"{study.path}: {key}.files has {names[same[0]]} recordings named {same[0]!r} "
                f"({', '.join(files)}); trial names must be unique, since results and figures "
                "are kept by name. Give each entry its own name, e.g. "
                f"{{ c3d = \"{files[0]}\", name = \"...\" }}, or rename the files")
    shared = ({r.c3d for r in study.poses if r.c3d} & {r.c3d for r in study.sit_to_stand if r.c3d})
    if shared:
        raise StudyError(f"{study.path}: {_rel(study, sorted(shared)[0])} is listed both in "
                         "poses.files and in sit_to_stand.files; a static pose is not a "
                         "sit-to-stand trial")


def _rel(study, path) -> str:
    try:
        return str(path.relative_to(study.root))
    except ValueError:
        return str(path)


def segment_labels(study) -> None:
    """Refuse a marker label named twice among the cluster and the anatomical markers.

    Raises
    ------
    StudyError
        A label repeated in ``segment.cluster``, or one marker given two roles
        (e.g. ``proximal`` and ``lateral_distal`` the same).
    """
    seg = study.segment
    twice = [lab for lab, n in Counter(seg.cluster).items() if n > 1]
    if twice:
        raise StudyError(f"{study.path}: segment.cluster lists {twice[0]!r} "
                         f"{Counter(seg.cluster)[twice[0]]} times ({list(seg.cluster)}); "
                         "name each cluster marker once")
    roles = ({f"segment.{r}": lab for r, lab in seg.landmarks.items()} if seg.kind == "thigh"
             else {f"segment.landmarks.{r}": lab for r, lab in seg.landmarks.items()})
    by_label: dict[str, list[str]] = {}
    for key, lab in roles.items():
        by_label.setdefault(lab, []).append(key)
    for lab, keys in by_label.items():
        if len(keys) > 1:
            raise StudyError(f"{study.path}: {' and '.join(keys)} are both {lab!r}; the segment "
                             "frame needs three different anatomical markers")


def anatomical_markers(segment: SegmentSpec, name: str, proximal: np.ndarray, lateral: np.ndarray,
                       medial: np.ndarray) -> None:
    """Refuse anatomical labels whose distances are not a thigh's (proximal swapped).

    The two distal markers (the epicondyles, ~0.1 m apart) lie much closer together
    than either lies to the proximal one (~0.4 m along the thigh).

    Parameters
    ----------
    proximal, lateral, medial : ndarray, shape (3,) — mean positions in a pose, in G [m]

    Raises
    ------
    StudyError
        Names the labels and the distances found.

    Examples
    --------
    >>> from imubio.study import load_study
    >>> study = load_study()
    >>> gt, lfe, mfe = np.array([0, 0, 0.9]), np.array([0.05, 0, 0.5]), np.array([-0.05, 0, 0.5])
    >>> anatomical_markers(study.segment, "pose_1", gt, lfe, mfe)          # a thigh: nothing to say
    >>> try:
    ...     anatomical_markers(study.segment, "pose_1", lfe, gt, mfe)      # trochanter given as lateral
    ... except StudyError as err:
    ...     print(str(err)[:60])
    pose 'pose_1': the distal markers segment.lateral_distal = '
    """
    seg = segment
    width = float(np.linalg.norm(lateral - medial))
    length = float(np.linalg.norm(proximal - 0.5 * (lateral + medial)))
    if width > MAX_WIDTH_OVER_LENGTH * length:
        raise StudyError(
            f"pose {name!r}: the distal markers segment.lateral_distal = {seg.lateral_distal!r} "
            f"and segment.medial_distal = {seg.medial_distal!r} are {number_text(width * 1e3)} mm apart, "
            f"but only {number_text(length * 1e3)} mm from segment.proximal = {seg.proximal!r}; on a "
            "thigh the epicondyles lie close together and far from the trochanter. The proximal "
            "label is swapped with a distal one: check these three labels")


@dataclass(frozen=True)
class _Anatomy:
    """What a segment kind's frame must show in the trials, and what to check when it does not.

    ``long_axis`` says what y_B is (superior for every kind, ISB); ``rise_sense`` is the sign
    of the rotation about z_B (the subject's right, ISB, for either side) from the trial's
    most inclined to its most upright moment in a sit-to-stand (0: not checked), counted only
    in trials that move y_B by ``min_motion_deg`` or more.
    """

    long_axis: str
    rise_sense: float
    min_motion_deg: float
    upside_down: str
    mirrored: str


def _anatomy(seg: SegmentSpec) -> _Anatomy:
    lab = seg.landmarks
    if seg.kind == "thigh":
        return _Anatomy(f"from the knee to segment.proximal = {seg.proximal!r}", -1.0, MIN_TRIAL_MOTION_DEG,
                        "the anatomical labels are wrong (proximal and distal swapped?)",
                        f"the labels segment.lateral_distal = {seg.lateral_distal!r} and "
                        f"segment.medial_distal = {seg.medial_distal!r} are swapped")
    keys = "segment.landmarks"
    if seg.kind == "shank":
        # seated, the knees are over or ahead of the feet, so the shank leans forward and comes
        # back upright (a rotation about +z_B) as the knee extends; the twin: 14–16° per rise
        return _Anatomy("from the malleoli's midpoint to the tibial condyles'", +1.0, MIN_SHANK_MOTION_DEG,
                        f"the condyles and malleoli are swapped ({keys}.lateral_condyle = "
                        f"{lab['lateral_condyle']!r} and medial_condyle = {lab['medial_condyle']!r} against "
                        f"lateral_malleolus = {lab['lateral_malleolus']!r} and medial_malleolus = "
                        f"{lab['medial_malleolus']!r})",
                        f"the lateral and medial labels are swapped ({keys}.lateral_malleolus = "
                        f"{lab['lateral_malleolus']!r} with medial_malleolus = {lab['medial_malleolus']!r}, "
                        f"lateral_condyle = {lab['lateral_condyle']!r} with medial_condyle = "
                        f"{lab['medial_condyle']!r})")
    if seg.kind == "foot":
        # y_B = z_B × x_B is normal to the sole; z_B follows segment.side, so a wrong side turns it down
        return _Anatomy("the normal to the heel–toe–fifth-metatarsal plane", 0.0, 0.0,
                        f"segment.side = {seg.side!r} is the wrong side, or {keys}.heel = {lab['heel']!r} and "
                        f"toe = {lab['toe']!r} are swapped", "")
    if seg.kind == "pelvis":
        return _Anatomy("the normal to the plane of the ASISs and the PSISs' midpoint", 0.0, 0.0,
                        f"the right and left labels are swapped ({keys}.right_asis = {lab['right_asis']!r} "
                        f"with left_asis = {lab['left_asis']!r}), or the ASISs with the PSISs "
                        f"(right_psis = {lab['right_psis']!r}, left_psis = {lab['left_psis']!r})", "")
    return _Anatomy("", 0.0, 0.0, "", "")


def _finite_frames(R_G_B: np.ndarray) -> np.ndarray:
    """A trial's R_G_B, shape (N, 3, 3), finite frames only."""
    R = np.asarray(R_G_B, float)
    return R[np.isfinite(R).all(axis=(1, 2))]


def _rise_sense(y: np.ndarray, z: np.ndarray, incl: np.ndarray) -> float:
    """Cosine between z_B and the axis of the turn from the most inclined to the most upright y_B."""
    i_flex, i_ext = int(np.argmax(incl)), int(np.argmin(incl))
    axis = np.cross(y[i_flex], y[i_ext])
    z_mean = z[i_flex] + z[i_ext]
    return float(axis @ z_mean / (np.linalg.norm(axis) * np.linalg.norm(z_mean)))


def anatomy_from_motion(segment: SegmentSpec, poses: dict[str, np.ndarray], up_G: np.ndarray,
                        sit_to_stand: bool = True) -> None:
    """Check ``segment.side`` and the anatomical labels against the trials' motion, per kind.

    In every kind's ISB frame y_B is superior, so at a trial's most upright moment (standing,
    or a foot flat on the floor) it lies within ``UPRIGHT_DEG`` of up; a frame built from
    swapped landmarks (a thigh's proximal and distal, a shank's condyles and malleoli, a
    foot's or pelvis' side) points it down. A thigh checks this in the trials that move it
    by ``MIN_TRIAL_MOTION_DEG`` (seated, its long axis is horizontal); the others in every trial.

    In a sit-to-stand (``sit_to_stand``) the turn from a trial's most inclined to its most
    upright moment has a known sense about z_B, which points to the subject's right for
    either side: −z_B for the thigh (extension), +z_B for the shank (back from its lean over
    the feet). A mirrored frame (``side`` wrong, or the lateral and medial labels swapped)
    turns z_B to the left, and the sense with it. The IMU cannot tell, since R_B_S is
    calibrated against the same frame; only the anatomy can.

    Parameters
    ----------
    segment : SegmentSpec
    poses : dict of str → ndarray, shape (N, 3, 3)
        Per trial, the segment frame R_G_B from the markers (``SegmentTrial.R_G_B``; NaN frames
        are skipped).
    up_G : ndarray, shape (3,) — the lab's up, unit, in G
    sit_to_stand : bool — the trials are sit-to-stands (else only the long axis is checked)

    Warns
    -----
    AnatomyWarning
        The long axis never points up, or every trial that moves shows a mirrored frame;
        names the segment, the trials, the labels and ``segment.side`` to check.
    DataQualityWarning
        Some trials, not all, turn the other way round (not sit-to-stands of this segment?).
    """
    seg, spec = segment, _anatomy(segment)
    if not spec.long_axis:
        return
    upright, senses = {}, {}
    for name, R_G_B in poses.items():
        R = _finite_frames(R_G_B)
        if len(R) < 2:
            continue
        y, z = R[:, :, 1], R[:, :, 2]
        incl = np.degrees(np.arccos(np.clip(y @ up_G, -1.0, 1.0)))
        moved = float(incl.max() - incl.min())
        if seg.kind == "thigh" and moved < MIN_TRIAL_MOTION_DEG:
            continue
        upright[name] = float(incl.min())
        if sit_to_stand and spec.rise_sense and moved >= spec.min_motion_deg:
            senses[name] = spec.rise_sense * _rise_sense(y, z, incl)
    if not upright:
        return
    side = f"segment.side = {seg.side!r}"
    if all(a > UPRIGHT_DEG for a in upright.values()):
        closest = ", ".join(f"{n} {a:.0f}°" for n, a in upright.items())
        warnings.warn(
            f"{seg.name!r} ({seg.kind}): its long axis y_B ({spec.long_axis}) never comes within "
            f"{UPRIGHT_DEG:g}° of up in any trial (closest: {closest}), yet in standing it points up: "
            f"{spec.upside_down}, "
            f"or poses.lab_up is not the lab's up; check these labels and {side}, and rerun. R_B_S and "
            "ω_B are in a wrong frame", AnatomyWarning, stacklevel=3)
        return  # upside down, the turn's sense says nothing more
    mirrored = [n for n, s in senses.items() if s < -0.5]
    if senses and len(mirrored) == len(senses):
        turn = "extends about +z_B" if spec.rise_sense < 0 else "comes back upright about −z_B"
        warnings.warn(
            f"{seg.name!r} ({seg.kind}): the segment frame is mirrored: in every sit-to-stand trial "
            f"({', '.join(mirrored)}) the {seg.kind} {turn} while standing up, but z_B (ISB) points to the "
            f"subject's right, about which that turn is {'negative' if spec.rise_sense < 0 else 'positive'}. "
            f"Either {side} is the wrong side, or {spec.mirrored}; fix it and rerun. R_B_S is about 180° "
            "off and every ω_B, force and figure is in the mirrored frame", AnatomyWarning, stacklevel=3)
    elif mirrored:
        warnings.warn(
            f"trial(s) {', '.join(mirrored)} turn the {seg.name!r} the other way round while standing up "
            f"than the study's other trials (about z_B, ISB): are they sit-to-stand trials of this "
            f"{seg.kind}?", DataQualityWarning, stacklevel=3)


# ------------------------------------------------------------------------------ trials
def trial_motion(name: str, R_G_B: np.ndarray, up_G: np.ndarray) -> None:
    """Warn of a sit-to-stand trial in which the thigh barely moves (a static recording?).

    Warns
    -----
    DataQualityWarning
        The long axis' inclination changes by less than ``MIN_TRIAL_MOTION_DEG``.
    """
    R = np.asarray(R_G_B)
    ok = np.isfinite(R).all(axis=(1, 2))
    if ok.sum() < 2:
        return
    incl = np.degrees(np.arccos(np.clip(R[ok, :, 1] @ up_G, -1.0, 1.0)))
    moved = float(incl.max() - incl.min())
    if moved < MIN_TRIAL_MOTION_DEG:
        warnings.warn(f"trial {name!r}: the thigh's inclination changes by only {number_text(moved, 2)}° "
                      f"(a sit-to-stand changes it by about 80°); is it a static recording listed "
                      "in sit_to_stand.files? Its comparison says little", DataQualityWarning,
                      stacklevel=3)
