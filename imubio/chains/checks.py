"""Checks of a study's recordings against what the data themselves can tell.

The chain (``imubio.chains.pipeline``) calls these at the step where each becomes possible, so a
wrong study or odd data raises or warns with a message that says what is wrong and what
to do, instead of ending in a crash deep inside or in a number that is silently wrong:

- the study's lists of recordings: unique trial names, no file listed twice
  (:func:`recording_lists`), and its marker labels (:func:`segment_labels`);
- the IMU's units against its values, and accelerometer and gyro axes that belong together
  (:func:`imu_units`, :func:`turn_axes`);
- the anatomical labels and ``segment.side`` against the anatomy
  (:func:`anatomical_markers`) and against the motion of the trials
  (:func:`anatomy_from_motion`), for each segment kind: in standing every segment's long
  axis points up, and in standing up the thigh extends about its medio-lateral axis z_B,
  which points to the subject's right for both sides (ISB), so ω_z < 0 while the thigh
  rises, and the shank comes back from its lean over the feet about +z_B;
- trials whose data do not move or do not agree as the study's other trials do
  (:func:`dead_channels`, :func:`trial_motion`, :func:`trial_agreement`).

Arrays are time-first; positions in metres in the lab frame G; angles in degrees.
"""

from __future__ import annotations

import warnings
from collections import Counter
from dataclasses import dataclass

import numpy as np

from imubio.errors import AnatomyWarning, DataQualityWarning, StudyError
from imubio.study import ImuSpec, SegmentSpec
from imubio.units import ACCEL_UNITS, LOCAL_GRAVITY, STANDARD_GRAVITY

#: A sit-to-stand moves the thigh's long axis by about 80°; a trial under this does not count.
MIN_TRIAL_MOTION_DEG = 20.0
#: A shank leans forward by ~10–20° over the feet in a rise; a trial under this says nothing of its sense.
MIN_SHANK_MOTION_DEG = 6.0
#: When standing (the most upright moment of a trial) the thigh's long axis is within this of up.
UPRIGHT_DEG = 45.0
#: Epicondyle width over thigh length is about 0.25; above this the labels are not a thigh's.
MAX_WIDTH_OVER_LENGTH = 0.6
#: A trial's ω RMSE above this fraction of the marker ω's RMS is flagged (the twin: ~3 %).
MAX_RELATIVE_RMSE = 0.25
#: A trial's ω RMSE this many times the median of the study's other trials is flagged.
RMSE_OUTLIER_FACTOR = 4.0
#: ... and only when it is also above this [°/s] (several °/s is ordinary noise and delay).
RMSE_OUTLIER_FLOOR_DPS = 3.0


def _fmt(x: float, digits: int = 3) -> str:
    """A number as text for a message (never ``np.float64(...)``)."""
    return f"{float(x):.{digits}g}"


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


# ----------------------------------------------------------------------------- the IMU
def _g_of(accel_raw: np.ndarray, zero: float, sens: float) -> float:
    """Median magnitude of the specific force [m/s²] if the values are in the given units."""
    return float(np.median(np.linalg.norm((accel_raw - zero) / sens, axis=1)))


def imu_units(imu: ImuSpec, accel: np.ndarray, gyro: np.ndarray, what: str, g: float = LOCAL_GRAVITY) -> None:
    """Check that a static recording's accelerometer reads about 1 g in the units ``imu`` (the
    study's ``[imu]``) gives.

    A static set is mostly still, so the median magnitude of the specific force is
    gravity. Values that read as 1 g only under another ``imu.accel_units`` (volts,
    m/s², g), or only on the gyro's channels, say which setting is wrong.

    Parameters
    ----------
    accel, gyro : ndarray, shape (N, 3) — as ``recordings.load_imu`` returns them (volts,
        or SI for channels the study gives in other units)

    Raises
    ------
    StudyError
        The accelerometer does not read about ``g``; names the setting to check.
    """
    from imubio import sensor
    from imubio.study.recordings import sensor_specs

    accel_spec, _ = sensor_specs(imu)
    unit = imu.accel_units
    seen = _g_of(accel, accel_spec.nominal_zero, accel_spec.nominal_sensitivity)
    if 0.7 * g <= seen <= 1.3 * g:
        return
    volts = sensor.spec_by_name(imu.accel_model)
    raw = accel / (ACCEL_UNITS[unit] or 1.0)  # the numbers as the file holds them
    reads = {"V": _g_of(raw, volts.nominal_zero, volts.nominal_sensitivity),
             "m/s^2": _g_of(raw, 0.0, 1.0), "g": _g_of(raw, 0.0, 1.0 / STANDARD_GRAVITY)}
    per_axis = ", ".join(_fmt(v) for v in np.median(raw, axis=0))
    head = (f"{what}: at rest the accelerometer channels {list(imu.accel_channels)} read "
            f"|f| ≈ {_fmt(seen)} m/s² as imu.accel_units = {unit!r} (median values {per_axis})"
            f"; gravity is {_fmt(g)} m/s²")
    fits = [u for u, v in reads.items() if u != unit and 0.7 * g <= v <= 1.3 * g]
    if fits:
        u = fits[0]
        looks = {"V": "volts", "m/s^2": "m/s²", "g": "g"}[u]
        both = {"V": " (imu.units = 'V' sets both sensors)",
                "m/s^2": " (imu.units = 'SI' sets m/s² and rad/s)"}.get(u, "")
        raise StudyError(f"{head}. The values look like {looks}: set imu.accel_units = {u!r}{both} "
                         "in the study file")
    for zero, sens in ((accel_spec.nominal_zero, accel_spec.nominal_sensitivity),
                       (volts.nominal_zero, volts.nominal_sensitivity), (0.0, 1.0)):
        if 0.7 * g <= _g_of(gyro, zero, sens) <= 1.3 * g:
            raise StudyError(f"{head}, and the gyro channels {list(imu.gyro_channels)} do "
                             "read it: imu.accel_channels and imu.gyro_channels look swapped")
    raise StudyError(f"{head}. Check imu.accel_units, imu.accel_model "
                     f"({imu.accel_model!r}) and imu.accel_channels")


def _turns(imu: ImuSpec, accel_raw: np.ndarray, gyro_raw: np.ndarray, fs: float):
    """Each stretch between two rests with one accelerometer axis up at both: (slice, up axis,
    the gyro integrated over it [rad, as the study's units make it], shape (3,))."""
    from imubio.rests import find_rests
    from imubio.study.recordings import sensor_specs

    accel_spec, gyro_spec = sensor_specs(imu)
    try:
        rests = find_rests(accel_raw, gyro_raw, fs)
    except ValueError:
        return
    f = [(accel_raw[r] - accel_spec.nominal_zero).mean(0) for r in rests]
    bias = np.mean([gyro_raw[r].mean(0) for r in rests], axis=0) if rests else 0.0
    for i in range(len(rests) - 1):
        u0, u1 = f[i] / np.linalg.norm(f[i]), f[i + 1] / np.linalg.norm(f[i + 1])
        if u0 @ u1 < np.cos(np.radians(10.0)):
            continue
        s = slice(rests[i].stop, rests[i + 1].start)
        theta = ((gyro_raw[s] - bias) / gyro_spec.nominal_sensitivity).sum(0) / fs
        yield s, int(np.argmax(np.abs(u0))), theta


def turn_axes(imu: ImuSpec, turn_angle_deg: float, accel_raw: np.ndarray, gyro_raw: np.ndarray,
              fs: float) -> str | None:
    """A note when the static set's turns show on another gyro axis than the one up.

    A turn about the vertical between two rests with accelerometer axis k up must show
    on gyro axis k; on another axis, the channel lists give the sensor's axes in
    different orders. Returns the note (for an error message), or None.
    """
    angle = np.radians(abs(turn_angle_deg))
    axes = "xyz"
    for s, up, theta in _turns(imu, accel_raw, gyro_raw, fs):
        k = int(np.argmax(np.abs(theta)))
        if 0.75 * angle <= np.linalg.norm(theta) <= 1.25 * angle and k != up:
            return (f"the turn at {_fmt(s.start / fs, 4)}–{_fmt(s.stop / fs, 4)} s, with "
                    f"accelerometer axis {axes[up]} ({imu.accel_channels[up]!r}) up, shows "
                    f"on gyro channel {imu.gyro_channels[k]!r} (the study's {axes[k]}): "
                    "imu.accel_channels and imu.gyro_channels must list the sensor's x, y, z "
                    "in the same order")
    return None


def turn_units(imu: ImuSpec, turn_angle_deg: float, accel_raw: np.ndarray, gyro_raw: np.ndarray,
               fs: float) -> str | None:
    """A note when the static set's turns integrate to 57.3 times (or 1/57.3 of) the turn angle.

    A gyro logged in °/s read as rad/s (``imu.gyro_units = "rad/s"``, or ``imu.units = "SI"``)
    integrates a 360° turn to 360 rad; one in rad/s read as °/s to 6.3°. Returns the note
    naming the key to set, or None (no turn fits either way, or one fits as given).

    Parameters
    ----------
    imu : ImuSpec — the study's ``[imu]``; turn_angle_deg : float — ``characterisation.turn_angle_deg``
    accel_raw, gyro_raw : ndarray, shape (N, 3) — the static set as ``recordings.load_imu`` gives it
    fs : float — its rate [Hz]
    """
    angle, deg = np.radians(abs(turn_angle_deg)), float(np.degrees(1.0))
    seen = [(s, float(np.linalg.norm(theta)) / angle) for s, _, theta in _turns(imu, accel_raw, gyro_raw, fs)]
    if not seen or any(0.75 <= r <= 1.25 for _, r in seen):
        return None
    for factor, given, looks in ((deg, "rad/s", "deg/s"), (1 / deg, "deg/s", "rad/s")):
        fits = [(s, r) for s, r in seen if 0.75 <= r / factor <= 1.25]
        if fits and imu.gyro_units == given:
            s, r = fits[0]
            return (f"the turn at {_fmt(s.start / fs, 4)}–{_fmt(s.stop / fs, 4)} s integrates to "
                    f"{r * abs(turn_angle_deg):.0f}° as imu.gyro_units = {given!r}, {_fmt(r)} times "
                    f"characterisation.turn_angle_deg = {turn_angle_deg:g}°: the gyro's values look like "
                    f"{looks}, read as {given}; set imu.gyro_units = \"{looks}\" in the study file"
                    + (" (imu.units = \"SI\" means m/s² and rad/s)" if given == "rad/s" else ""))
    return None


def dead_channels(imu: ImuSpec, name: str, accel_raw: np.ndarray, gyro_raw: np.ndarray) -> None:
    """Warn of an IMU channel that is constant through a trial (dead or unplugged).

    Warns
    -----
    DataQualityWarning
        Names the trial and channel.
    """
    labels = list(imu.accel_channels) + list(imu.gyro_channels)
    values = np.hstack([accel_raw, gyro_raw])
    dead = [lab for lab, span in zip(labels, np.ptp(values, axis=0), strict=True) if span == 0]
    if dead:
        warnings.warn(f"trial {name!r}: IMU channel(s) {dead} do not change at all during the "
                      "trial (a dead or unplugged channel); its ω and force are wrong. Check the "
                      "sensor and its cable, or leave the trial out of sit_to_stand.files",
                      DataQualityWarning, stacklevel=3)


# --------------------------------------------------------------------------- anatomy
#: A noise record's length [s]: refused below the first, warned below the second (the Allan
#: deviation's bias instability sits at τ of tens to hundreds of seconds; docs/noise.md).
NOISE_RECORD_S = (60.0, 600.0)
#: |ω| above this in any 1-s mean of a noise record [°/s]: the sensor was moved.
NOISE_STILL_DPS = 3.0


def noise_record(name: str, omega_S: np.ndarray, fs: float) -> None:
    """Refuse a ``[noise]`` record too short or not still for an Allan deviation; warn when short.

    Parameters
    ----------
    omega_S : ndarray, shape (N, 3) — the calibrated gyro [rad/s]; fs — its rate [Hz]

    Raises
    ------
    StudyError
        Under the first of :data:`NOISE_RECORD_S` (seconds), or a 1-s mean of |ω| above :data:`NOISE_STILL_DPS`.

    Warns
    -----
    DataQualityWarning
        Under the second: the long-τ figures (bias instability, rate
        random walk) are not resolved.
    """
    seconds = len(omega_S) / fs
    short, enough = NOISE_RECORD_S
    what = ("a still recording of the sensor alone, at least 10 minutes (better an hour or two), as "
            "[noise] files")
    if seconds < short:
        raise StudyError(f"[noise] {name!r} is {_fmt(seconds, 3)} s long; the Allan deviation needs {what}")
    block = max(int(fs), 1)
    n = len(omega_S) // block
    means = np.degrees(np.linalg.norm(omega_S[:n * block].reshape(n, block, 3).mean(axis=1), axis=1))
    if np.nanmax(means) > NOISE_STILL_DPS:
        k = int(np.nanargmax(means))
        raise StudyError(f"[noise] {name!r} is not still: the gyro turns at {_fmt(means[k], 3)} °/s around "
                         f"{_fmt(k * block / fs, 4)} s (a still sensor reads its noise, well under "
                         f"{NOISE_STILL_DPS:g} °/s in any second); the Allan deviation needs {what}")
    if seconds < enough:
        warnings.warn(f"[noise] {name!r} is {_fmt(seconds / 60, 3)} min long: its white noise is measured, but "
                      "the bias instability and rate random walk sit at averaging times it cannot resolve "
                      "(they need 10 minutes at least, better an hour or two)", DataQualityWarning, stacklevel=3)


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
            f"and segment.medial_distal = {seg.medial_distal!r} are {_fmt(width * 1e3)} mm apart, "
            f"but only {_fmt(length * 1e3)} mm from segment.proximal = {seg.proximal!r}; on a "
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


def _pose_series(trial) -> np.ndarray:
    """R_G_B of a trial, shape (N, 3, 3), finite frames only: from MarkerKinematics or an array."""
    R = np.asarray(getattr(trial, "R_G_B", trial), float)
    return R[np.isfinite(R).all(axis=(1, 2))]


def _rise_sense(y: np.ndarray, z: np.ndarray, incl: np.ndarray) -> float:
    """Cosine between z_B and the axis of the turn from the most inclined to the most upright y_B."""
    i_flex, i_ext = int(np.argmax(incl)), int(np.argmin(incl))
    axis = np.cross(y[i_flex], y[i_ext])
    z_mean = z[i_flex] + z[i_ext]
    return float(axis @ z_mean / (np.linalg.norm(axis) * np.linalg.norm(z_mean)))


def anatomy_from_motion(segment: SegmentSpec, marker_trials: dict, up_G: np.ndarray,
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
    marker_trials : dict of str → MarkerKinematics, or of str → ndarray, shape (N, 3, 3)
        Per trial, the segment frame R_G_B from the markers (NaN frames are skipped).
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
    for name, trial in marker_trials.items():
        R = _pose_series(trial)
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
        warnings.warn(f"trial {name!r}: the thigh's inclination changes by only {_fmt(moved, 2)}° "
                      f"(a sit-to-stand changes it by about 80°); is it a static recording listed "
                      "in sit_to_stand.files? Its comparison says little", DataQualityWarning,
                      stacklevel=3)


def _disagreement(omega_imu: np.ndarray, omega_markers: np.ndarray) -> tuple[float, float]:
    """RMS of the difference and RMS of the marker ω [input unit], over finite samples."""
    both = np.isfinite(omega_imu).all(1) & np.isfinite(omega_markers).all(1)
    a, b = omega_imu[both], omega_markers[both]
    if not both.any():
        return np.nan, np.nan
    return float(np.sqrt(np.mean((a - b) ** 2))), float(np.sqrt(np.mean(b ** 2)))


def gyro_follows_markers(name: str, omega_markers_B: np.ndarray, omega_gyro_B: np.ndarray) -> bool:
    """False, with a warning, when a trial's gyro does not follow its markers at all.

    Before the delay is known: the RMS difference at zero delay above half the marker
    ω's RMS (a delay of a few ms leaves a few per cent). Such a trial would pull the
    delay estimate of every other trial to the edge of its window.

    Parameters
    ----------
    omega_markers_B, omega_gyro_B : ndarray, shape (N, 3) — on the same samples [rad/s]

    Warns
    -----
    DataQualityWarning
    """
    rmse, size = _disagreement(np.degrees(omega_gyro_B), np.degrees(omega_markers_B))
    if np.isfinite(rmse) and rmse > RMSE_OUTLIER_FLOOR_DPS and rmse > 2 * MAX_RELATIVE_RMSE * size:
        warnings.warn(f"trial {name!r}: the gyro does not follow the markers (ω differs by "
                      f"{_fmt(rmse, 3)} °/s RMS on a motion of {_fmt(size, 3)} °/s); it sits out "
                      "of the delay estimate. A gyro channel may be dead, sign-flipped or wired to "
                      "another axis in this trial (check its IMU channels), or its IMU file is "
                      "another trial's (check its entry in sit_to_stand.files)", DataQualityWarning,
                      stacklevel=3)
        return False
    return True


def trial_agreement(comparisons: dict) -> None:
    """Warn of trials whose gyro-against-marker ω disagree far beyond noise.

    Per trial, over the samples that enter the metrics and all three axes: the RMSE of
    gyro against marker ω is flagged when it is above ``RMSE_OUTLIER_FLOOR_DPS`` and
    either above ``MAX_RELATIVE_RMSE`` of the marker ω's own RMS (the gyro does not
    follow the motion) or above ``RMSE_OUTLIER_FACTOR`` times the median of the study's
    other trials.

    Parameters
    ----------
    comparisons : dict of str → pipeline.TrialComparison

    Warns
    -----
    DataQualityWarning
        Names the trial, its RMSE, the motion's size and the other trials' median.
    """
    rows = {}
    for name, c in comparisons.items():
        _, imu, mark, _ = next(iter(c.pairs()))  # ω in °/s
        rows[name] = _disagreement(imu, mark)
    for name, (rmse, size) in rows.items():
        others = [r for n, (r, _) in rows.items() if n != name]
        typical = float(np.median(others)) if others else np.nan
        poor = rmse > MAX_RELATIVE_RMSE * size or (others and rmse > RMSE_OUTLIER_FACTOR * typical)
        if rmse > RMSE_OUTLIER_FLOOR_DPS and poor:
            than = f"; the study's other trials: median {_fmt(typical, 2)} °/s" if others else ""
            warnings.warn(
                f"trial {name!r}: gyro and marker ω disagree by {_fmt(rmse, 3)} °/s RMS, "
                f"{100 * rmse / size:.0f} % of the motion's {_fmt(size, 3)} °/s{than}. A gyro "
                "channel may be dead, sign-flipped or wired to another axis in this trial, or "
                "the trial is not a sit-to-stand; check its IMU channels before using its numbers",
                DataQualityWarning, stacklevel=3)


#: A trial's own lag this far [s] from the trials' median, or beyond ``filters.max_delay_s`` by
#: this much, marks its files as another trial's (the twin's trials scatter by under 1 ms about
#: the median; two rises paired across trials lie 80 ms and more from it).
DRAG_FLOOR_S = 0.010
#: The gyro's peak |ω| off the markers' by more than this fraction (the twin: under 3 %).
PEAK_RATIO_OFF = 0.25
#: The search for a trial's own lag spans this many times ``filters.max_delay_s``, and at least
#: :data:`OWN_LAG_MIN_S` [s]: a mispaired trial's lies outside the study's window (the twin's:
#: 81–166 ms), and a wider one finds spurious peaks in a trial with little motion left.
OWN_LAG_SPAN, OWN_LAG_MIN_S = 4.0, 0.2
#: A trial's own lag counts only when its usable peak |ω| is this fraction of the trials' median:
#: a fast rise whose saturated stretch is left out keeps 11 °/s of 117 (the twin), too little
#: motion to place its lag within 10 ms.
OWN_LAG_MOTION = 0.25


def _own_lag_s(x: np.ndarray, y: np.ndarray, fs: float, window_s: float) -> float:
    """A trial's own lag of ``y`` behind ``x`` [s]; NaN when none within ±``window_s``."""
    from imubio.errors import DegenerateInputError
    from imubio.signals import estimate_lag_multi

    try:
        return float(estimate_lag_multi([(x, y)], fs, max_lag_s=window_s))
    except DegenerateInputError:
        return float("nan")


def _peak_ratio(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Peak |ω| of the markers ``x`` and of the gyro ``y`` [°/s], over the samples both have."""
    both = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
    if not both.any():
        return np.nan, np.nan
    return tuple(float(np.degrees(np.linalg.norm(v[both], axis=1).max())) for v in (x, y))


def mispaired_trials(pairs: dict, fs: float, max_delay_s: float) -> list[str]:
    """The trials whose IMU and marker files look like two recordings, each named in a warning.

    A trial paired with another trial's IMU file follows its markers well enough at zero delay
    (two rises of one subject look alike) but drags the study's pooled delay. Its own lag,
    estimated alone over a wider window than the study's, lies far from the other trials'
    (more than :data:`DRAG_FLOOR_S` from their median, with three trials or more whose usable
    motion places a lag, :data:`OWN_LAG_MOTION`) or lies outside ``±filters.max_delay_s`` by
    as much, or its gyro's peak |ω| differs from its markers' by more than :data:`PEAK_RATIO_OFF`.

    Parameters
    ----------
    pairs : dict of str → (ndarray, ndarray), each shape (N, 3)
        Per trial, marker ω_B on the IMU's samples and gyro ω_B (NaN: left out) [rad/s].
    fs : float — the IMU rate [Hz]
    max_delay_s : float — ``filters.max_delay_s`` [s]

    Returns
    -------
    list of str
        The trials to leave out of the delay; empty when every trial is suspect (then the
        gyro's scale, not the pairing, is the likelier fault, and the warning says so).

    Warns
    -----
    DataQualityWarning
        Names each suspect trial, its own lag and peaks against the others'.
    """
    lengths = [len(x) / fs for x, _ in pairs.values()]
    if not lengths:
        return []
    window = min(max(OWN_LAG_SPAN * max_delay_s, OWN_LAG_MIN_S), 0.25 * min(lengths))
    peaks = {n: _peak_ratio(x, y) for n, (x, y) in pairs.items()}
    moving = OWN_LAG_MOTION * np.nanmedian([px for px, _ in peaks.values()])
    own = {n: _own_lag_s(x, y, fs, max(window, max_delay_s)) for n, (x, y) in pairs.items()
           if peaks[n][0] >= moving}
    finite = [v for v in own.values() if np.isfinite(v)]
    typical = float(np.median(finite)) if finite else np.nan
    suspect = {}
    for name in pairs:
        lag = own.get(name, 0.0)  # not measured: not suspect by its lag
        outside = not np.isfinite(lag) or abs(lag) > max_delay_s + DRAG_FLOOR_S
        far = outside or (len(finite) >= 3 and abs(lag - typical) > DRAG_FLOOR_S)
        px, py = peaks[name]
        off = np.isfinite(px) and px > 0 and abs(py / px - 1.0) > PEAK_RATIO_OFF
        if far or off:
            suspect[name] = far, off
    for name in suspect:
        lag = ("not measured (too little motion)" if name not in own else f"no lag within ±{window * 1e3:.0f} ms"
               if not np.isfinite(own[name]) else f"{own[name] * 1e3:.1f} ms")
        px, py = peaks[name]
        every = len(suspect) == len(pairs)
        warnings.warn(
            f"trial {name!r} drags the study's delay: its files may be another trial's (its own gyro "
            f"lag behind the markers {lag}, the trials' median {typical * 1e3:.1f} ms; its gyro's peak "
            f"|ω| {_fmt(py)} °/s against its markers' {_fmt(px)} °/s). "
            + ("Every trial looks so, so they all stay in the delay: the gyro's scale may be off "
               "(characterisation.calibration, imu.gyro_units) rather than the pairing. " if every else
               "It sits out of the delay estimate. ")
            + "Check that its entry in sit_to_stand.files pairs the IMU file and the marker file of one "
            "recording", DataQualityWarning, stacklevel=3)
    return [] if len(suspect) == len(pairs) else list(suspect)
