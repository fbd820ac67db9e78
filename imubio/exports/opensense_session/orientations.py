"""Every sensor's segment of a session in OpenSim's ground O for one trial, on the optical frames,
from the IMUs with their headings agreed and from the markers (the package's notes: Headings)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imubio import rotations
from imubio.chains import joint_imu
from imubio.chains.orientation import heading_offset, remove_heading_offset
from imubio.errors import DegenerateInputError, StudyError
from imubio.exports.opensim_export import R_O_E, _quat

__all__ = ["HEADINGS", "SessionTrial", "session_columns", "heading_base", "session_orientations"]

#: How the sensors' headings are made to agree (module notes).
HEADINGS = ("markers", "base")
#: Segment kinds in the order a base is chosen by default (the most proximal first).
_BASE_ORDER = ("pelvis", "thigh", "shank", "foot")


@dataclass(frozen=True)
class SessionTrial:
    """One trial of a session in OpenSim's ground O (y up), every sensor on the optical frames.

    Attributes
    ----------
    name : str
    time : ndarray, shape (N,) — the trial's optical frames [s]
    imu : dict of str → ndarray, shape (N, 4) — ``<body>_imu`` → q_O_B from the IMU, headings
        agreed (module notes); NaN outside the IMU's recording
    markers : dict of str → ndarray, shape (N, 4) — ``<body>_imu`` → q_O_B from the markers
    still : slice — the still start the headings were matched over
    heading_turn_deg : float — θ: the turn about O's y [°] that puts the base segment's forward
        direction along O's x at the still start (the setup files apply −θ)
    """

    name: str
    time: np.ndarray
    imu: dict
    markers: dict
    still: slice
    heading_turn_deg: float


def session_columns(session) -> dict[str, str]:
    """Each sensor's column, ``<body>_imu`` after its ``segment.opensim_body``, by sensor name.

    Raises
    ------
    StudyError
        A sensor's segment has no OpenSim body (a ``cluster`` or ``rigid_body``, which have no
        default), or two sensors are on one body (OpenSense needs one IMU a body).
    """
    columns: dict[str, str] = {}
    for sensor, study in session.studies.items():
        body = study.segment.opensim_body
        if not body:
            raise StudyError(f"{session.path}: sensor {sensor!r} is on a {study.segment.kind!r} segment, which "
                             "has no OpenSim body by default; name the body its IMU is on under "
                             "[sensors.segment] (e.g. opensim_body = \"femur_r\")")
        other = next((s for s, c in columns.items() if c == f"{body}_imu"), None)
        if other is not None:
            raise StudyError(f"{session.path}: sensors {other!r} and {sensor!r} are both on the OpenSim body "
                             f"{body!r}; OpenSense takes one IMU a body: give one of them another "
                             "segment.opensim_body, or export one with --sensor NAME")
        columns[sensor] = f"{body}_imu"
    return columns


def heading_base(session, base: str | None = None) -> str:
    """The sensor whose forward direction is put along OpenSim's x: ``base``, or by default the
    most proximal segment's (pelvis, then thigh, shank, foot; the first listed on a tie).

    Raises
    ------
    StudyError
        ``base`` is not one of the session's sensors.
    """
    if base is not None:
        if base not in session.studies:
            raise StudyError(f"{session.path}: the heading base {base!r} is not a sensor of the study; it lists "
                             f"{', '.join(session.sensors)} (--heading-base NAME)")
        return base
    rank = {kind: k for k, kind in enumerate(_BASE_ORDER)}
    return min(session.sensors, key=lambda s: rank.get(session.studies[s].segment.kind, len(rank)))


def _check_trial(chains: dict, name: str) -> None:
    for sensor, result in chains.items():
        if name not in result.trial_names:
            raise StudyError(f"trial {name!r}: sensor {sensor!r} has no data for it (its chain kept "
                             f"{', '.join(result.trial_names) or 'no trial'}); check that sensor's IMU channels "
                             "and markers in the trial's file, or leave the trial out of the session")


def _imu_on(result, name: str, time: np.ndarray) -> np.ndarray:
    """The segment's IMU orientation R_W_B (filter earth frame W, z up) on ``time`` (N, 3, 3)."""
    t_imu, _, q_W_B = joint_imu._imu_segment_quat(result, name)
    return joint_imu._on_quat(t_imu, q_W_B, time)


def _markers_on(result, name: str, time: np.ndarray, R_W_G: np.ndarray) -> np.ndarray:
    """The segment's marker frame in W (z up, the lab's heading) on ``time`` (N, 3, 3)."""
    t_mk, _, R_G_B = result.segment_pose(name)
    R_G_B = np.asarray(R_G_B, float)
    if len(t_mk) != len(time) or not np.allclose(t_mk, time, atol=1e-9):
        R_G_B = joint_imu._on(t_mk, R_G_B, time)
    return R_W_G @ R_G_B


def _turned(R_W_B: np.ndarray, offset_rad: float) -> np.ndarray:
    """R_W_B turned about W's z (up) by −offset; NaN frames kept NaN."""
    ok = np.isfinite(R_W_B).all(axis=(1, 2))
    out = np.full_like(R_W_B, np.nan)
    out[ok] = rotations.matrix_from_quat(remove_heading_offset(rotations.quat_from_matrix(R_W_B[ok]), offset_rad))
    return out


def _heading_by_markers(imu: dict, markers: dict, still: np.ndarray, name: str) -> dict:
    out = {}
    for sensor, R_W_B in imu.items():
        ok = still & np.isfinite(markers[sensor]).all(axis=(1, 2)) & np.isfinite(R_W_B).all(axis=(1, 2))
        if not ok.any():
            raise DegenerateInputError(f"trial {name!r}: sensor {sensor!r}'s segment has no marker frame in the "
                                       "still start; heading='markers' needs one there: use heading='base'")
        offset = heading_offset(rotations.quat_from_matrix(R_W_B[ok]), rotations.quat_from_matrix(markers[sensor][ok]))
        out[sensor] = _turned(R_W_B, offset)
    return out


def _heading_by_joints(session, imu: dict, still: np.ndarray, base: str, name: str) -> dict:
    """Each joint's distal segment turned so its z is parallel to the proximal's (from the base out)."""
    out = {base: imu[base]}
    pending = list(session.joints)
    while pending:
        joint = next((j for j in pending if (j.proximal in out) != (j.distal in out)), None)
        if joint is None:
            break
        pending.remove(joint)
        known, other = (joint.proximal, joint.distal) if joint.proximal in out else (joint.distal, joint.proximal)
        ok = still & np.isfinite(out[known]).all(axis=(1, 2)) & np.isfinite(imu[other]).all(axis=(1, 2))
        turn = joint_imu._parallel_axes_turn(out[known], imu[other], ok)   # makes other's z parallel to known's
        out[other] = _turned(imu[other], -turn)
    missing = [s for s in imu if s not in out]
    if missing:
        raise StudyError(f"{session.path}: heading='base' matches the headings through [[joints]], and sensor(s) "
                         f"{', '.join(repr(s) for s in missing)} are joined to the base {base!r} by none; list the "
                         "joints between them, or use heading='markers' (trial "
                         f"{name!r})")
    return out


def _forward_heading_rad(R_O_B: np.ndarray) -> float:
    """θ: the angle about O's y from O's x to the segment's forward direction up × z_B (mean of the rows)."""
    z = R_O_B[:, :, 2]
    forward = np.cross([0.0, 1.0, 0.0], z)
    ok = np.isfinite(forward).all(axis=1) & (np.hypot(forward[:, 0], forward[:, 2]) > 0.5)
    if not ok.any():
        raise DegenerateInputError("the base segment's medio-lateral axis is near vertical at the still start; "
                                   "its forward direction is unknown: choose another --heading-base")
    # a turn by +θ about y takes x = (1, 0, 0) to (cos θ, 0, −sin θ)
    return float(np.angle(np.mean(np.exp(1j * np.arctan2(-forward[ok, 2], forward[ok, 0])))))


def session_orientations(session, chains: dict, name: str, R_O_G: np.ndarray, *, heading: str = "markers",
                         base: str | None = None) -> SessionTrial:
    """Every sensor's segment in O for trial ``name``, from the IMUs (headings agreed) and the markers.

    Parameters
    ----------
    session : imubio.study.session.Session
    chains : dict of str → imubio.contract.ChainResult
        Each sensor's chain, by sensor name.
    name : str
        A trial of the session.
    R_O_G : ndarray, shape (3, 3)
        Lab frame G to OpenSim's ground O (:func:`imubio.files.opensim_files.opensim_from_lab`).
    heading : {"markers", "base"}
        How the headings are made to agree (module notes).
    base : str, optional
        The heading base (:func:`heading_base`).

    Raises
    ------
    StudyError
        A sensor has no data for the trial, or (``"base"``) is joined to the base by no joint.
    DegenerateInputError
        No still start (the headings need one), or no marker frame in it (``"markers"``).
    """
    if heading not in HEADINGS:
        raise StudyError(f"heading is {heading!r}; expected one of {', '.join(HEADINGS)}")
    _check_trial(chains, name)
    columns, base = session_columns(session), heading_base(session, base)
    time, _, _ = chains[base].segment_pose(name)
    time = np.asarray(time, float)
    R_W_G = R_O_E.T @ np.asarray(R_O_G, float)
    imu = {s: _imu_on(r, name, time) for s, r in chains.items()}
    markers = {s: _markers_on(r, name, time, R_W_G) for s, r in chains.items()}
    # the still start from every gyro, not from the filters (their start-up transient reads tens of °/s)
    rates = np.column_stack([joint_imu._gyro_rate_dps(r, name, time) for r in chains.values()])
    still = joint_imu.still_start(time, rates, name)
    mask = np.zeros(len(time), bool)
    mask[still] = True
    if heading == "markers":
        imu = _heading_by_markers(imu, markers, mask, name)
    else:
        imu = _heading_by_joints(session, imu, mask, base, name)
    R_O_B_imu = {s: R_O_E @ R for s, R in imu.items()}
    theta = _forward_heading_rad(R_O_B_imu[base][still])
    return SessionTrial(name, time, {columns[s]: _quat(R) for s, R in R_O_B_imu.items()},
                        {columns[s]: _quat(np.asarray(R_O_G) @ (R_W_G.T @ R)) for s, R in markers.items()},
                        still, float(np.degrees(theta)))
