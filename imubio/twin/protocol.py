"""The twin's protocol: the characterisation set, the static poses, the sit-to-stand
trials, and how each recording is made from its motion (markers, IMU volts, truth).

Each recording is a smooth analytic function of time: the thigh's pose (``R_W_A``, hip
joint centre) from minimum-jerk shank and thigh angle profiles of a planar
ankle-knee-hip chain with the foot on the floor, small out-of-plane abduction and axial
rotation, and a few-tenths-of-a-degree postural sway; or, for the characterisation set,
the sensor's own pose on a slightly tilted table. Its derivatives come from
:func:`imubio.twin.body.rigid_body_kinematics`; the sensor chain from :mod:`imubio.twin.sensors`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from imubio.joints import joint_angles
from imubio.twin.body import (
    DEG,
    Geometry,
    Sway,
    min_jerk,
    rigid_body_kinematics,
    shank_pose_fn,
    smooth_bump,
    specific_force_at,
    subject_frame,
    thigh_rotation,
    unit_vectors,
)
from imubio.twin.config import TwinConfig, named_rng
from imubio.twin.sensors import bias_drift, dropouts, imu_volts, lab_frame, marker_noise, still_volts


@dataclass
class _StsParams:
    t_on: float
    rise: float
    duration: float
    beta: tuple            # shank forward inclination: seated, at seat-off, standing [rad]
    theta: tuple           # thigh inclination from vertical (+ hip behind knee):
                           # seated, change during flexion momentum, standing [rad]
    abd: tuple             # (sit, stand, bump) degrees
    rot: tuple
    foot_W: np.ndarray     # floor point under the ankle, W
    sway: Sway
    ext_frac: float        # extension (seat-off to standing) as a fraction of the rise

    @property
    def seat_off(self) -> float:
        return self.t_on + (1.0 - self.ext_frac) * self.rise


def _sts_params(config, geo, rng, rise, duration_extra, ext_frac):
    t_on = config.quiet_sit_s + rng.uniform(0.0, 0.3)
    dur = t_on + rise + config.quiet_stand_s + duration_extra
    dur = np.ceil(dur * config.point_rate) / config.point_rate
    beta = tuple(np.array([5.0 + rng.uniform(-2, 2), 15.0 + rng.uniform(-3, 3),
                           2.0 + rng.uniform(-1, 1)]) * DEG)
    theta = tuple(np.array([92.0 + rng.uniform(-2, 2), -2.0 + rng.uniform(-0.5, 0.5),
                            3.0 + rng.uniform(-1, 1)]) * DEG)
    abd = (rng.uniform(4, 8), rng.uniform(1, 3), -rng.uniform(1, 3))
    rot = (-rng.uniform(5, 10), -rng.uniform(1, 4), rng.uniform(2, 4))
    foot = np.array([1.2, 0.9, 0.0]) + np.append(rng.uniform(-0.02, 0.02, 2), 0.0)
    return _StsParams(t_on, rise, dur, beta, theta, abd, rot, foot,
                      Sway(rng, 0.25, 0.0015), ext_frac)


def sts_sagittal(p: _StsParams, geo: Geometry, t):
    """Planar ankle-knee-hip chain with the foot on the floor, driven by minimum-jerk
    shank and thigh angle profiles: the shank leans forward during the flexion-momentum
    phase (onset to seat-off) and comes back during extension; the thigh rotates a
    little on the seat, then extends from seat-off to standing. Returns the hip and
    knee (forward, up) [m], the thigh inclination θ [rad] and the extension progress."""
    s1 = min_jerk((t - p.t_on) / (p.seat_off - p.t_on))
    s2 = min_jerk((t - p.seat_off) / (p.ext_frac * p.rise))
    b0, bm, b1 = p.beta
    beta = b0 + (bm - b0) * s1 + (b1 - bm) * s2
    th0, dth1, th1 = p.theta
    theta = th0 + dth1 * s1 + (th1 - th0 - dth1) * s2
    lt, ls, ha = geo.thigh_length, geo.shank_length, geo.ankle_height
    knee = np.stack([ls * np.sin(beta), ha + ls * np.cos(beta)], axis=-1)
    hip = knee + lt * np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    return hip, knee, theta, s2


def _sts_pose_fn(p: _StsParams, geo: Geometry, config: TwinConfig):
    R_W_D = subject_frame(config)
    m = config.mirror
    lateral = 0.0

    def pose(t):
        hip, _, theta, sz = sts_sagittal(p, geo, t)
        ext = np.clip((t - p.seat_off) / (p.ext_frac * p.rise), 0.0, 1.0)
        abd = (p.abd[0] + (p.abd[1] - p.abd[0]) * sz + p.abd[2] * smooth_bump(ext)) * DEG
        rot = (p.rot[0] + (p.rot[1] - p.rot[0]) * sz + p.rot[2] * smooth_bump(ext)) * DEG
        rv, dp = p.sway(t)
        w = (0.3 + 0.7 * sz)[:, None]
        R = R_W_D @ Rotation.from_rotvec(w * rv).as_matrix() @ thigh_rotation(theta, abd, rot, m)
        pos = (p.foot_W + hip[:, :1] * R_W_D[:, 0] + hip[:, 1:] * R_W_D[:, 1]
               + lateral * R_W_D[:, 2] + w * dp)
        return R, pos

    return pose


#: The five static poses: (name, thigh inclination θ, abduction, internal rotation [deg],
#: hip (forward, up) [m], sway scale). Chosen so gravity in B spans three dimensions.
_POSES = (
    ("standing", 3.0, 2.0, 0.0, (-0.02, 0.92), 1.0),
    ("sitting", 90.0, 6.0, -8.0, (-0.38, 0.49), 0.3),
    ("foot on a step, thigh rotated in", 45.0, -4.0, 20.0, (-0.02, 0.92), 1.3),
    ("standing, leg abducted", 8.0, 28.0, 5.0, (-0.02, 0.93), 1.5),
    ("knee raised, thigh rotated out", 75.0, 12.0, -25.0, (-0.02, 0.93), 1.5),
)


def _pose_fn(spec, config, rng):
    _, th, ab, ro, hip, sw = spec
    R_W_D = subject_frame(config)
    m = config.mirror
    jit = rng.uniform(-1.0, 1.0, 3)
    R_D_A = thigh_rotation(np.array([(th + jit[0]) * DEG]), np.array([(ab + jit[1]) * DEG]),
                            np.array([(ro + jit[2]) * DEG]), m)[0]
    base = np.array([1.2, 0.9, 0.0]) + hip[0] * R_W_D[:, 0] + hip[1] * R_W_D[:, 1]
    sway = Sway(rng, 0.25 * sw, 0.0015 * sw)

    def pose(t):
        rv, dp = sway(t)
        R = R_W_D @ Rotation.from_rotvec(rv).as_matrix() @ R_D_A
        return R, base + dp

    return pose


# ----------------------------------------------------------------------------- characterisation

_FACES = {  # rotation taking the named sensor axis to the vertical
    "+x": Rotation.from_euler("y", -90, degrees=True), "-x": Rotation.from_euler("y", 90, degrees=True),
    "+y": Rotation.from_euler("x", 90, degrees=True), "-y": Rotation.from_euler("x", -90, degrees=True),
    "+z": Rotation.identity(), "-z": Rotation.from_euler("x", 180, degrees=True),
}


def _char_protocol(config: TwinConfig, rng):
    """Segments of the characterisation recording and the per-rest truth.

    Six rests (each axis up and down), then for z, x, y up: rest, 360° hand turn about
    the table normal, rest. Transitions by hand (lift, turn over, put down).
    """
    az = rng.uniform(0, 2 * np.pi)
    n_table = np.array([np.sin(config.table_tilt_deg * DEG) * np.cos(az),
                        np.sin(config.table_tilt_deg * DEG) * np.sin(az),
                        np.cos(config.table_tilt_deg * DEG)])
    R_table = Rotation.align_vectors([n_table], [[0.0, 0.0, 1.0]])[0]
    place0 = np.array([0.6, 0.4, 0.75])

    def placement(face):
        yaw = Rotation.from_euler("z", rng.uniform(-180, 180), degrees=True)
        e_ax = unit_vectors(np.append(rng.normal(size=2), 0.0))
        flat = Rotation.from_rotvec(e_ax * rng.uniform(0, config.table_face_error_deg) * DEG)
        R = (R_table * flat * yaw * _FACES[face]).as_matrix()
        return R, place0 + np.append(rng.uniform(-0.03, 0.03, 2), 0.0)

    segs = []          # (kind, t0, t1, data)
    rests = []         # (name, t0, t1, R_W_S)
    t = 0.5
    seq = ["+x", "-x", "+y", "-y", "+z", "-z", "+z", "+x", "+y"]
    turn_after = {6: "z", 7: "x", 8: "y"}
    R_prev = p_prev = None
    for i, face in enumerate(seq):
        R, pos = placement(face)
        if R_prev is not None:
            ang = Rotation.from_matrix(R_prev.T @ R).magnitude()
            dur = 2.0 + 1.2 * ang / np.pi + rng.uniform(0, 0.4)
            segs.append(("move", t, t + dur, (R_prev, p_prev, R, pos)))
            t += dur
        rest = config.char_rest_s if i < 6 else config.turn_rest_s
        rest += rng.uniform(0.0, 0.5)
        segs.append(("rest", t, t + rest, (R, pos)))
        rests.append((f"{face} up", t, t + rest, R))
        t += rest
        if i in turn_after:
            dur = config.turn_s + rng.uniform(0, 0.5)
            ripple = rng.uniform(0.02, 0.04) * 2 * np.pi
            segs.append(("turn", t, t + dur, (R, pos, n_table, ripple)))
            t += dur
            rest = config.turn_rest_s + rng.uniform(0.0, 0.5)
            segs.append(("rest", t, t + rest, (R, pos)))
            rests.append((f"{face} up after turn about {turn_after[i]}", t, t + rest, R))
            t += rest
        R_prev, p_prev = R, pos
    duration = np.ceil((t + 0.5) * config.point_rate) / config.point_rate
    segs.insert(0, ("rest", -10.0, segs[0][1], segs[0][3]))
    segs.append(("rest", t, duration + 10.0, (R_prev, p_prev)))
    return segs, rests, duration, n_table


def _char_pose_fn(segs):
    def pose(t):
        R, p = np.empty((t.size, 3, 3)), np.empty((t.size, 3))
        for kind, t0, t1, data in segs:
            sel = (t >= t0) & (t < t1)
            if not sel.any():
                continue
            tau = (t[sel] - t0) / (t1 - t0)
            if kind == "rest":
                R[sel], p[sel] = data[0], data[1]
            elif kind == "move":
                R1, p1, R2, p2 = data
                rv = Rotation.from_matrix(R1.T @ R2).as_rotvec()
                s = min_jerk(tau)[:, None]
                R[sel] = R1 @ Rotation.from_rotvec(s * rv).as_matrix()
                p[sel] = p1 + s * (p2 - p1) + 0.06 * smooth_bump(tau)[:, None] * np.array([0, 0, 1.0])
            else:  # turn: 360° about the table normal, min-jerk plus a hand's ripple
                R1, p1, n, ripple = data
                phi = 2 * np.pi * min_jerk(tau) + ripple * smooth_bump(tau) * np.sin(6 * np.pi * tau)
                R[sel] = Rotation.from_rotvec(phi[:, None] * n).as_matrix() @ R1
                p[sel] = p1 + 0.01 * smooth_bump(tau)[:, None] * np.array([1.0, 0, 0])
        return R, p

    return pose


# ----------------------------------------------------------------------------- recordings

@dataclass
class _Recording:
    name: str
    kind: str                   # "characterisation", "pose", "sts"
    duration: float
    points: np.ndarray          # (N, M, 3) in G [m], NaN gaps
    point_labels: list
    volts: np.ndarray           # (N_imu, 6)
    t_imu: np.ndarray           # IMU sample labels [s]
    gyro_sat: np.ndarray
    accel_sat: np.ndarray
    truth_rows: np.ndarray | None = None       # (N_imu, 8) sts truth
    pose_rows: np.ndarray | None = None        # (N, 11) sts pose truth at point times
    meta: dict = field(default_factory=dict)
    params: _StsParams | None = None           # sts only: the motion's parameters
    rate_hz: float | None = None               # still only: the logger's rate (else imu_rate)
    channels: list | None = None               # analog labels of ``volts`` (None: the thigh's)
    shank: dict | None = None                  # TwinConfig.shank: the shank unit's truth


def _times(config, duration):
    t_start = (config.first_frame - 1) / config.point_rate
    n_p = int(round(duration * config.point_rate))
    n_i = int(round(duration * config.imu_rate)) if config.imu_source == "c3d" else \
        int(np.floor(duration * config.imu_rate))
    return t_start, t_start + np.arange(n_p) / config.point_rate, \
        t_start + np.arange(n_i) / config.imu_rate


def _body_recording(config, geo, unit, name, kind, pose, duration, rng, with_anatomy,
                    long_gap=None, shank=None):
    t_start, t_p, t_i = _times(config, duration)
    # the motion functions take time from the start of the recording
    def pose_t(t):
        return pose(t - t_start)

    R_W_G = lab_frame(config)
    R_G_W = R_W_G.T

    def sensor_signals(t):
        R, p, om, omd, acc = rigid_body_kinematics(pose_t, t)
        f_A = specific_force_at(R, acc, om, omd, geo.sensor_A, config.g)
        return om @ geo.R_A_S, f_A @ geo.R_A_S          # rows: R_S_A @ v

    volts, gsat, asat = imu_volts(config, unit, sensor_signals, t_i, rng)
    # markers
    R, p = pose_t(t_p)
    pts_A = list(geo.cluster_A)
    labels = list(config.cluster_labels)
    if with_anatomy:
        pts_A += [geo.landmarks_A["GT"], geo.landmarks_A["LFE"], geo.landmarks_A["MFE"]]
        labels += [config.proximal_label, config.lateral_distal_label, config.medial_distal_label]
    pts_A = np.array(pts_A)
    pts_W = p[:, None, :] + np.einsum("nij,mj->nmi", R, pts_A)
    pts_G = pts_W @ R_G_W.T + marker_noise(config, rng, pts_W.shape)
    mask = dropouts(config, rng, t_p.size, 4, long_gap)
    pts_G[:, :4][mask] = np.nan
    rec = _Recording(name, kind, duration, pts_G, labels, volts, t_i, gsat, asat)
    # truth
    R, pc, om, omd, acc = rigid_body_kinematics(pose_t, t_i)
    om_B = om @ geo.R_A_B
    f_B = specific_force_at(R, acc, om, omd, geo.com_A, config.g) @ geo.R_A_B
    rec.meta = {"peak_omega_deg_s": float(np.degrees(np.linalg.norm(om_B, axis=1).max())),
                "n_gyro_saturated": int(gsat.sum()), "n_accel_saturated": int(asat.sum()),
                "duration_s": float(duration),
                "marker_missing_fraction": [float(x) for x in np.isnan(pts_G[:, :, 0]).mean(0)]}
    if kind == "sts":
        rec.truth_rows = np.column_stack([t_i, om_B, f_B, gsat.astype(float)])
        Rp, pp = pose_t(t_p)
        R_G_B = R_G_W @ Rp @ geo.R_A_B
        q = Rotation.from_matrix(R_G_B).as_quat(scalar_first=True)
        q *= np.sign(q[:, :1]) + (q[:, :1] == 0)
        com_G = (pp + Rp @ geo.com_A) @ R_G_W.T
        rec.pose_rows = np.column_stack([t_p, q, com_G])
    else:
        Rp, _ = pose_t(t_p)
        R_G_B = R_G_W @ Rp @ geo.R_A_B
        up_B = np.einsum("nji,j->ni", R_G_B, R_G_W @ np.array([0, 0, 1.0]))
        rec.meta["mean_up_in_B"] = [float(x) for x in unit_vectors(up_B.mean(0))]
        rec.meta["mean_R_G_B"] = Rotation.from_matrix(R_G_B).mean().as_matrix().round(12).tolist()
    if shank is not None:
        _add_shank(config, geo, shank, rec, pose_t, t_start, t_p, t_i, with_anatomy)
    return rec


def _add_shank(config, geo, shank, rec, pose_t, t_start, t_p, t_i, with_anatomy):
    """Add the shank unit's volts, the shank's markers and its truth to a body recording.

    ``shank = (sgeo, sunit, knee_deg, rng)``: the shank's geometry, its unit, the knee's
    JCS angles as a function of the motion's time [°], and the shank's own random stream
    (the thigh's draws are left as they were).
    """

    sgeo, sunit, knee_deg, rng = shank
    spose = shank_pose_fn(pose_t, lambda t: knee_deg(t - t_start), geo, config)
    R_G_W = lab_frame(config).T

    def sensor_signals(t):
        R, p, om, omd, acc = rigid_body_kinematics(spose, t)
        f_K = specific_force_at(R, acc, om, omd, sgeo.sensor_A, config.g)
        return om @ sgeo.R_A_S, f_K @ sgeo.R_A_S

    volts, gsat, asat = imu_volts(config, sunit, sensor_signals, t_i, rng)
    R, p = spose(t_p)
    pts_K = list(sgeo.cluster_A)
    labels = list(config.shank_cluster_labels)
    if with_anatomy:
        pts_K += [sgeo.landmarks_A[k] for k in ("LM", "MM", "LTC", "MTC")]
        labels += list(config.shank_landmark_labels)
    pts_W = p[:, None, :] + np.einsum("nij,mj->nmi", R, np.array(pts_K))
    pts_G = pts_W @ R_G_W.T + marker_noise(config, rng, pts_W.shape)
    pts_G[:, :4][dropouts(config, rng, t_p.size, 4)] = np.nan
    rec.points = np.concatenate([rec.points, pts_G], axis=1)
    rec.point_labels = rec.point_labels + labels
    rec.volts = np.hstack([rec.volts, volts])
    rec.channels = (list(config.accel_labels) + list(config.gyro_labels)
                    + list(config.shank_accel_labels) + list(config.shank_gyro_labels))
    Rk, _, om, omd, acc = rigid_body_kinematics(spose, t_i)
    om_B = om @ sgeo.R_A_B
    f_B = specific_force_at(Rk, acc, om, omd, sgeo.com_A, config.g) @ sgeo.R_A_B
    meta = {"peak_omega_deg_s": float(np.degrees(np.linalg.norm(om_B, axis=1).max())),
            "n_gyro_saturated": int(gsat.sum()), "n_accel_saturated": int(asat.sum()),
            "duration_s": float(rec.duration),
            "marker_missing_fraction": [float(x) for x in np.isnan(pts_G[:, :, 0]).mean(0)]}
    out = {"meta": meta}
    R_G_Bs = R_G_W @ R @ sgeo.R_A_B
    if rec.kind == "sts":
        out["truth_rows"] = np.column_stack([t_i, om_B, f_B, gsat.astype(float)])
        q = Rotation.from_matrix(R_G_Bs).as_quat(scalar_first=True)
        q *= np.sign(q[:, :1]) + (q[:, :1] == 0)
        com_G = (p + R @ sgeo.com_A) @ R_G_W.T
        out["pose_rows"] = np.column_stack([t_p, q, com_G])
        Rt, _ = pose_t(t_p)
        knee = joint_angles(R_G_W @ Rt @ geo.R_A_B, R_G_Bs, "knee", config.side)
        out["knee_rows"] = np.column_stack([t_p, knee])
        meta["peak_knee_flexion_deg"] = float(knee[:, 0].max())
    else:
        up_B = np.einsum("nji,j->ni", R_G_Bs, R_G_W @ np.array([0, 0, 1.0]))
        meta["mean_up_in_B"] = [float(x) for x in unit_vectors(up_B.mean(0))]
        meta["mean_R_G_B"] = Rotation.from_matrix(R_G_Bs).mean().as_matrix().round(12).tolist()
    rec.shank = out




def _characterisation(config, unit, rng):
    segs, rests, duration, n_table = _char_protocol(config, rng)
    pose = _char_pose_fn(segs)
    t_start, t_p, t_i = _times(config, duration)
    def pose_t(t):
        return pose(t - t_start)

    def sensor_signals(t):
        R, p, om, omd, acc = rigid_body_kinematics(pose_t, t)
        return om, specific_force_at(R, acc, om, omd, np.zeros(3), config.g)

    volts, gsat, asat = imu_volts(config, unit, sensor_signals, t_i, rng)
    rec = _Recording("characterisation", "characterisation", duration,
                     np.zeros((t_p.size, 0, 3)), [], volts, t_i, gsat, asat)
    R, _, om, _, _ = rigid_body_kinematics(pose_t, t_i)
    rec.meta = {
        "duration_s": float(duration),
        "table_normal_W": [float(x) for x in n_table],
        "peak_omega_deg_s": float(np.degrees(np.linalg.norm(om, axis=1).max())),
        "n_gyro_saturated": int(gsat.sum()),
        "rests": [{"name": nm, "start_s": float(t0 + t_start), "stop_s": float(t1 + t_start),
                   "up_in_S": [float(x) for x in Rr.T @ np.array([0, 0, 1.0])]}
                  for nm, t0, t1, Rr in rests],
        "turns": [{"start_s": float(t0 + t_start), "stop_s": float(t1 + t_start),
                   "angle_deg": 360.0, "axis_in_S": [float(x) for x in d[0].T @ d[2]]}
                  for kind, t0, t1, d in segs if kind == "turn"],
    }
    return rec


def _drift_levels(config, rng):
    """Each channel's bias instability B and rate random walk K, in SI (accel x, y, z, gyro x, y, z)."""
    g, deg = config.g, DEG
    B = np.array([config.accel_bias_instability_ug * 1e-6 * g] * 3 + [config.gyro_bias_instability_dps * deg] * 3)
    K = np.array([config.accel_rate_random_walk_ug_rts * 1e-6 * g] * 3 +
                 [config.gyro_rate_random_walk_dps_rts * deg] * 3)
    spread = config.drift_spread
    return B * (1 + rng.uniform(-spread, spread, 6)), K * (1 + rng.uniform(-spread, spread, 6))


def _still(config, unit, rng):
    """The long still recording: the sensor on the table (z up) for ``still_duration_s``,
    with bias drift; the logger keeps block means of ``imu_rate / still_rate_hz`` samples.

    The drift is drawn for the whole recording from the recording's own stream, so the
    other recordings are unchanged; the chain runs at the IMU rate (:func:`still_volts`).
    """
    B, K = _drift_levels(config, rng)
    block = int(round(config.imu_rate / config.still_rate_hz))
    n_out = int(round(config.still_duration_s * config.still_rate_hz))
    n = n_out * block
    tilt = Rotation.from_rotvec([config.table_tilt_deg * DEG, 0.0, 0.0]).as_matrix()
    f_S = tilt.T @ np.array([0.0, 0.0, config.g])
    # the drift at the logger's rate (it moves far slower), held over each block, in volts
    drift = bias_drift(rng, n_out, config.still_rate_hz, B, K)
    drift *= np.concatenate([np.linalg.norm(unit.accel_M, axis=1), np.linalg.norm(unit.gyro_M, axis=1)])
    drift_V = np.repeat(drift, block, axis=0)
    volts, gsat, asat = still_volts(config, unit, f_S, n, rng, drift_V)
    out = volts.reshape(n_out, block, 6).mean(axis=1)
    t_start = (config.first_frame - 1) / config.still_rate_hz
    t_out = t_start + np.arange(n_out) / config.still_rate_hz
    rec = _Recording("still", "still", config.still_duration_s, np.zeros((n_out, 0, 3)), [], out, t_out,
                     gsat.reshape(n_out, block).any(1), asat.reshape(n_out, block).any(1),
                     rate_hz=config.still_rate_hz)
    rec.meta = {"duration_s": float(config.still_duration_s), "rate_hz": config.still_rate_hz,
                "block_mean_of_imu_samples": block, "up_in_S": [float(x) for x in tilt.T @ [0, 0, 1.0]],
                "n_gyro_saturated": int(gsat.sum()), "n_accel_saturated": int(asat.sum()),
                "bias_instability_SI": [float(x) for x in B], "rate_random_walk_SI_rts": [float(x) for x in K]}
    return rec


#: The knee in each static pose (with TwinConfig.shank): flexion, adduction, internal
#: rotation [°], each jittered by ±2°; with the thigh's pose, gravity spans the shank's 3-D.
_POSE_KNEE = ((4.0, 1.0, 2.0), (88.0, 2.0, 5.0), (75.0, 3.0, 12.0), (6.0, 1.0, 0.0), (95.0, 2.0, -8.0))


def _constant_knee(angles_deg):
    a = np.asarray(angles_deg, float)
    return lambda t: np.broadcast_to(a, (np.size(t), 3))


def _sts_knee(p: _StsParams, geo: Geometry, rng):
    """The knee's JCS angles through a sit-to-stand [°]: flexion from the planar chain
    (thigh inclination plus shank lean), small adduction and internal rotation going from
    their seated to their standing values with the extension, plus a bump on the way."""
    a0, a1, ab = rng.uniform(1.0, 3.0), rng.uniform(0.0, 1.5), rng.uniform(-1.0, 1.0)
    r0, r1, rb = rng.uniform(4.0, 7.0), rng.uniform(1.0, 3.0), rng.uniform(-2.0, 2.0)

    def knee(t):
        _, _, theta, s2 = sts_sagittal(p, geo, t)
        s1 = min_jerk((t - p.t_on) / (p.seat_off - p.t_on))
        b0, bm, b1 = p.beta
        beta = b0 + (bm - b0) * s1 + (b1 - bm) * s2
        ext = np.clip((t - p.seat_off) / (p.ext_frac * p.rise), 0.0, 1.0)
        add = a0 + (a1 - a0) * s2 + ab * smooth_bump(ext)
        rot = r0 + (r1 - r0) * s2 + rb * smooth_bump(ext)
        return np.column_stack([np.degrees(theta + beta), add, rot])

    return knee


def simulate_recordings(config: TwinConfig, geo: Geometry, unit, shank=None):
    """Every recording of the study in order: characterisation, poses, sit-to-stand, and the
    long still recording (when ``still_duration_s`` > 0).

    ``shank = (sgeo, sunit)`` adds the shank unit (TwinConfig.shank): its own
    characterisation recording after the thigh's, and its volts, markers and truth in
    every pose and trial, all from streams of its own.
    """
    yield _characterisation(config, unit, named_rng(config, "characterisation"))
    if shank is not None:
        rec = _characterisation(config, shank[1], named_rng(config, "characterisation shank"))
        rec.name = "characterisation_shank"
        rec.channels = list(config.shank_accel_labels) + list(config.shank_gyro_labels)
        yield rec
    for i, spec in enumerate(_POSES[:config.n_poses]):
        rng = named_rng(config, f"pose_{i + 1}")
        extra = None
        if shank is not None:
            rng_s = named_rng(config, f"pose_{i + 1} shank")
            knee = _constant_knee(np.array(_POSE_KNEE[i]) + rng_s.uniform(-2.0, 2.0, 3))
            extra = (*shank, knee, rng_s)
        rec = _body_recording(config, geo, unit, f"pose_{i + 1}", "pose",
                              _pose_fn(spec, config, rng), config.pose_duration_s, rng, True,
                              shank=extra)
        rec.meta["description"] = spec[0]
        yield rec
    trials = [(f"sts_natural_{i + 1}", r) for i, r in enumerate(config.natural_rise_s)]
    trials += [(f"sts_fast_{i + 1}", r) for i, r in enumerate(config.fast_rise_s)]
    for name, rise in trials:
        rng = named_rng(config, name)
        fast = name.startswith("sts_fast")
        ext = 0.7 if fast else 0.72 + rng.uniform(-0.02, 0.02)
        p = _sts_params(config, geo, rng, rise, rng.uniform(0.0, 0.3), ext)
        long_gap = None
        if name == config.long_gap_trial_name:       # one longer gap, from seat-off
            run = int(round(config.long_gap_s * config.point_rate))
            long_gap = (config.long_gap_marker, int(round(p.seat_off * config.point_rate)), run)
        extra = None
        if shank is not None:
            rng_s = named_rng(config, f"{name} shank")
            extra = (*shank, _sts_knee(p, geo, rng_s), rng_s)
        rec = _body_recording(config, geo, unit, name, "sts", _sts_pose_fn(p, geo, config),
                              p.duration, rng, False, long_gap, shank=extra)
        t_start = (config.first_frame - 1) / config.point_rate
        rec.meta.update({"movement_onset_s": t_start + p.t_on, "seat_off_s": t_start + p.seat_off,
                         "standing_s": t_start + p.t_on + p.rise, "rise_time_s": p.rise})
        if rec.shank is not None:
            rec.shank["meta"].update({k: rec.meta[k] for k in ("movement_onset_s", "seat_off_s",
                                                               "standing_s", "rise_time_s")})
        rec.params = p
        yield rec
    if config.still_duration_s > 0:
        yield _still(config, unit, named_rng(config, "still"))


