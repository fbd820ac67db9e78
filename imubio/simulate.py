"""The digital twin of Kamnik et al.: a simulated lab that writes the default ``data/``.

The paper's recordings are not public, so the notebooks run on files this module
writes: C3D files with optical markers (Optotrak-like, 100 Hz) and the inertial
sensor's six analog outputs (ADXL203 ×2, ADXRS150 ×3, 500 Hz, in volts), a study
file, and the ground truth in open formats. :func:`generate` writes them all;
``python -m imubio generate --out DIR`` calls it and rewrites ``data/`` byte for byte.

How a recording is made
-----------------------
1. Motion. Each recording is a smooth analytic function of time: the thigh's pose
   (``R_W_A``, hip joint centre) from minimum-jerk shank and thigh angle profiles of a
   planar ankle-knee-hip chain with the foot on the floor, small out-of-plane abduction and
   axial rotation, and a few-tenths-of-a-degree postural sway; or, for the
   characterisation set, the sensor's own pose on a slightly tilted table.
   ``W`` is the true world frame (z exactly up, gravity ``(0, 0, -g)``); the
   optical lab frame ``G`` is ``W`` tilted by ``lab_tilt_deg``.
2. Kinematics. Angular velocity, angular acceleration and point accelerations come
   from fourth-order central differences of that function with a 0.2 ms step
   (truncation and round-off errors below 1e-6 in SI units).
3. Sensor. On a fine grid (≥ 5 kHz) aligned with the IMU's true sample instants:
   volts = zero + 3×3 sensitivity (cross-axis, chip/board misalignment) · signal
   (+ gyro g-sensitivity) + white noise at the datasheet density, a single-pole
   low-pass (50 Hz / 40 Hz), clipping at the output rails, sampling, 12-bit ADC.
4. Markers. Rigid 4-marker cluster and anatomical markers, in ``G``, white noise
   per lab axis (larger along the camera depth), short dropouts on cluster markers.

Everything random is drawn from ``numpy.random.SeedSequence(seed, spawn_key=(k,))``
with ``k`` a fixed number per purpose (CRC-32 of its name), so one recording's
draws do not depend on the others'.
"""

from __future__ import annotations

import json
import sys
import zlib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.signal import lfilter, lfilter_zi
from scipy.spatial.transform import Rotation

from imubio.errors import ImubioError

__all__ = ["TwinConfig", "generate"]

_DEG = np.pi / 180.0


# ----------------------------------------------------------------------------- config

@dataclass(frozen=True)
class TwinConfig:
    """Every knob of the digital twin; the defaults build the committed ``data/``.

    All lengths in metres, times in seconds, rates in Hz, angles in degrees unless
    a name says otherwise. Tuples, never arrays, so a config is hashable and
    printable. Sensor values default to the Analog Devices datasheets (ADXL203,
    ADXRS150); spreads are half-widths of uniform draws of each unit's true value.

    Examples
    --------
    >>> cfg = TwinConfig.small(imu_source="csv", imu_rate=256.0)
    >>> cfg.imu_source, cfg.n_natural, cfg.figure
    ('csv', 1, False)
    """

    seed: int = 20050614
    study_name: str = "imubio digital twin of Kamnik et al."
    # --- labels and side
    side: str = "right"
    cluster_labels: tuple[str, ...] = ("RTC1", "RTC2", "RTC3", "RTC4")
    proximal_label: str = "RGT"
    lateral_distal_label: str = "RLFE"
    medial_distal_label: str = "RMFE"
    accel_labels: tuple[str, str, str] = ("IMU_AX", "IMU_AY", "IMU_AZ")
    gyro_labels: tuple[str, str, str] = ("IMU_GX", "IMU_GY", "IMU_GZ")
    # --- rates and files
    point_rate: float = 100.0
    imu_rate: float = 500.0           # analog rate of the C3D ("c3d") or CSV rate ("csv")
    imu_source: str = "c3d"           # "c3d": IMU as analog channels; "csv": separate CSV
    first_frame: int = 1
    point_units: str = "mm"
    # --- measurement sets
    n_poses: int = 5
    pose_duration_s: float = 3.0
    natural_rise_s: tuple[float, ...] = (1.75, 1.95, 2.15)
    fast_rise_s: tuple[float, ...] = (0.9,)
    quiet_sit_s: float = 2.5
    quiet_stand_s: float = 2.5
    char_rest_s: float = 6.0
    turn_s: float = 6.0
    turn_rest_s: float = 4.0
    # --- geometry of the experiment
    R_B_S_euler_deg: tuple[float, float, float] = (35.0, -55.0, 120.0)  # intrinsic "ZYX"
    lever_arm_B: tuple[float, float, float] | None = None  # sensor → COM in B; None: from sensor site
    sensor_site_A: tuple[float, float, float] = (0.065, -0.150, 0.055)
    tape_error_sd_m: float = 0.003
    clock_offset_s: float = 0.0037
    lab_tilt_deg: float = 0.2
    lab_tilt_azimuth_deg: float = 30.0
    table_tilt_deg: float = 0.2
    table_face_error_deg: float = 0.1
    heading_deg: float = 12.0
    subject_height_m: float = 1.72
    subject_mass_kg: float = 72.0
    com_fraction: float = 0.4095
    g: float = 9.81
    # --- markers (Optotrak 3020-like)
    marker_noise_m: float = 1.0e-4
    marker_noise_depth_m: float = 1.5e-4
    depth_axis: int = 1               # lab axis along the camera depth (0=x, 1=y, 2=z)
    dropout_fraction: float = 0.02
    dropout_max_run: int = 8
    long_gap_s: float = 0.3           # one longer gap of one cluster marker in sts_natural_2
    # --- accelerometer ADXL203 (datasheet, Vs = 5 V)
    accel_sensitivity_V_per_g: float = 1.000
    accel_sensitivity_spread: float = 0.04
    accel_zero_V: float = 2.5
    accel_zero_spread_g: float = 0.100
    accel_noise_ug_rtHz: float = 110.0
    accel_bandwidth_hz: float = 50.0
    accel_cross_axis: float = 0.015
    accel_chip_misalignment_deg: float = 1.0
    accel_rails_V: tuple[float, float] = (0.1, 4.9)
    # --- gyroscope ADXRS150 (datasheet, Vs = 5 V)
    gyro_sensitivity_mV_per_dps: float = 12.5
    gyro_sensitivity_spread: float = 0.10
    gyro_zero_V: float = 2.5
    gyro_zero_spread_dps: float = 16.0
    gyro_noise_dps_rtHz: float = 0.05
    gyro_bandwidth_hz: float = 40.0
    gyro_misalignment_deg: float = 1.0
    gyro_g_sensitivity_dps_per_g: float = 0.2
    gyro_rails_V: tuple[float, float] = (0.25, 4.75)
    # --- acquisition
    adc_bits: int = 12
    adc_range_V: tuple[float, float] = (0.0, 5.0)
    fine_rate_min_hz: float = 5000.0
    # --- outputs
    figure: bool = True
    readme: bool = True

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise ImubioError(f"TwinConfig: side is {self.side!r}; expected 'right' or 'left'")
        if self.imu_source not in ("c3d", "csv"):
            raise ImubioError(f"TwinConfig: imu_source is {self.imu_source!r}; expected 'c3d' or 'csv'")
        ratio = self.imu_rate / self.point_rate
        if self.imu_source == "c3d" and abs(ratio - round(ratio)) > 1e-9:
            raise ImubioError(
                f"TwinConfig: imu_rate {self.imu_rate:g} Hz is not an integer multiple of "
                f"point_rate {self.point_rate:g} Hz, which a C3D file needs; choose another "
                "rate or imu_source='csv'")
        if len(self.cluster_labels) != 4:
            raise ImubioError(f"TwinConfig: cluster_labels has {len(self.cluster_labels)} "
                              "labels; the twin's cluster has 4 markers")
        if not 1 <= self.n_poses <= 5:
            raise ImubioError(f"TwinConfig: n_poses is {self.n_poses}; the twin has 1 to 5 poses")

    @classmethod
    def small(cls, **overrides) -> "TwinConfig":
        """A reduced study that generates in a few seconds (tests, examples).

        Three poses, one natural and one fast trial, short rests, no figure or README;
        any field may be overridden. Rests stay ≥ 2 s so that the characterisation still
        finds every rest (it trims their ends and needs ≥ 1 s of stillness).
        """
        base = dict(n_poses=3, pose_duration_s=2.0, natural_rise_s=(1.8,), fast_rise_s=(0.9,),
                    quiet_sit_s=2.0, quiet_stand_s=2.0, char_rest_s=2.0, turn_s=5.0,
                    turn_rest_s=2.0, figure=False, readme=False)
        base.update(overrides)
        return cls(**base)

    @property
    def n_natural(self) -> int:
        """Number of natural-speed sit-to-stand trials."""
        return len(self.natural_rise_s)

    @property
    def mirror(self) -> float:
        """+1 for a right thigh, -1 for a left one (mirrors lateral coordinates)."""
        return 1.0 if self.side == "right" else -1.0


def _rng(config: TwinConfig, name: str) -> np.random.Generator:
    """Independent, named random stream: SeedSequence(seed, spawn_key=(crc32(name),))."""
    key = zlib.crc32(name.encode("ascii"))
    return np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(key,)))


# ----------------------------------------------------------------------------- helpers

def _mj(tau):
    """Minimum-jerk position profile 10τ³ − 15τ⁴ + 6τ⁵ on [0, 1], 0 before, 1 after."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)


def _bump(tau):
    """Smooth bump sin³(πτ) on [0, 1] (zero value, slope and curvature at both ends)."""
    tau = np.clip(tau, 0.0, 1.0)
    return np.sin(np.pi * tau) ** 3


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _skew_vee(W):
    """Axial vector of the antisymmetric part of (…, 3, 3)."""
    A = 0.5 * (W - np.swapaxes(W, -1, -2))
    return np.stack([A[..., 2, 1], A[..., 0, 2], A[..., 1, 0]], axis=-1)


def _rot(axis, angle):
    return Rotation.from_rotvec(np.asarray(axis, float) * angle).as_matrix()


class _Sway:
    """Postural sway: sums of slow sinusoids (0.1–0.7 Hz), smooth and differentiable."""

    def __init__(self, rng: np.random.Generator, rot_deg: float, pos_m: float):
        self.f = rng.uniform(0.1, 0.7, size=(2, 3, 3))
        self.ph = rng.uniform(0, 2 * np.pi, size=(2, 3, 3))
        self.amp = np.array([rot_deg * _DEG, pos_m]) / np.sqrt(3.0)

    def __call__(self, t):
        arg = 2 * np.pi * self.f[None] * t[:, None, None, None] + self.ph[None]
        s = np.sin(arg).sum(axis=-1) * self.amp[None, :, None] / np.sqrt(1.5)
        return s[:, 0], s[:, 1]   # rotation vector [rad], translation [m], each (N, 3)


_D1 = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0
_D2 = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0


def _kinematics(pose, t, h=2.0e-4, chunk=40000):
    """Rigid-body kinematics of ``pose(t) -> (R_W_X (N,3,3), p_W (N,3))`` at times t.

    Returns R_W_X, p_W, omega_X (in X, rad/s), omega_dot_X (rad/s²) and the
    acceleration of X's origin in W (m/s²), by 5-point central differences.
    ``omega_dot`` uses Ω̇ = asym(Rᵀ R̈) since Ṙᵀ Ṙ is symmetric.
    """
    t = np.asarray(t, float)
    n = t.size
    R0 = np.empty((n, 3, 3)); p0 = np.empty((n, 3))
    om = np.empty((n, 3)); omd = np.empty((n, 3)); acc = np.empty((n, 3))
    for s in range(0, n, chunk):
        tt = t[s:s + chunk]
        Rs, ps = zip(*(pose(tt + k * h) for k in (-2, -1, 0, 1, 2)))
        Rs = np.stack(Rs); ps = np.stack(ps)
        Rc = Rs[2]
        Rd = np.tensordot(_D1, Rs, axes=1) / h
        Rdd = np.tensordot(_D2, Rs, axes=1) / h ** 2
        RcT = np.swapaxes(Rc, -1, -2)
        R0[s:s + chunk] = Rc
        p0[s:s + chunk] = ps[2]
        om[s:s + chunk] = _skew_vee(RcT @ Rd)
        omd[s:s + chunk] = _skew_vee(RcT @ Rdd)
        acc[s:s + chunk] = np.tensordot(_D2, ps, axes=1) / h ** 2
    return R0, p0, om, omd, acc


def _specific_force(R_W_X, acc_W, om, omd, r_X, g):
    """Specific force at body point r_X (in X): Rᵀ(a − g_vec) + ω̇×r + ω×(ω×r), in X."""
    g_W = np.array([0.0, 0.0, -g])
    f = np.einsum("nji,nj->ni", R_W_X, acc_W - g_W)
    r = np.broadcast_to(np.asarray(r_X, float), f.shape)
    return f + np.cross(omd, r) + np.cross(om, np.cross(om, r))


# ----------------------------------------------------------------------------- subject

@dataclass
class _Geometry:
    """Thigh landmarks in the anatomical frame A (origin hip joint centre, x anterior,
    y from knee to hip, z to the subject's right), and what the study builds from them."""

    thigh_length: float
    shank_length: float
    ankle_height: float
    landmarks_A: dict          # GT, LFE, MFE (3,)
    cluster_A: np.ndarray      # (4, 3)
    R_A_B: np.ndarray          # (3, 3)
    com_A: np.ndarray          # (3,)
    R_B_S: np.ndarray
    lever_arm_B: np.ndarray    # sensor origin → COM, in B (true)
    sensor_A: np.ndarray       # sensor origin in A
    R_A_S: np.ndarray


def _segment_frame(gt, lfe, mfe, side):
    """The contract's thigh frame B from GT, LFE, MFE (independent re-implementation)."""
    knee = 0.5 * (lfe + mfe)
    y = _unit(gt - knee)
    zr = (lfe - mfe) if side == "right" else (mfe - lfe)
    z = _unit(zr - np.sum(zr * y, axis=-1, keepdims=True) * y)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1), knee


def _geometry(config: TwinConfig) -> _Geometry:
    scale = config.subject_height_m / 1.741           # de Leva (1996) male stature
    lt = 0.4222 * scale                               # thigh: hip to knee joint centre
    ls = 0.4340 * scale                               # shank: knee to lateral malleolus
    m = config.mirror
    lm = {"GT": np.array([-0.010, -0.015, 0.085 * m]),
          "LFE": np.array([-0.005, -lt, 0.048 * m]),
          "MFE": np.array([-0.005, -lt, -0.047 * m])}
    # rigid plate on the lateral thigh, 55 % down, normal lateral and 17° anterior
    centre = np.array([0.012, -0.24, 0.095 * m])
    normal = _unit([0.3, 0.0, m])
    e1 = _unit(np.cross(normal, [0.0, 1.0, 0.0]))
    e2 = np.cross(normal, e1)
    ang = np.array([15.0, 105.0, 200.0, 290.0]) * _DEG
    rad = np.array([0.060, 0.072, 0.055, 0.078])
    cluster = (centre + 0.008 * normal
               + rad[:, None] * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2))
    R_A_B, knee = _segment_frame(lm["GT"], lm["LFE"], lm["MFE"], config.side)
    com_A = lm["GT"] + config.com_fraction * (knee - lm["GT"])
    R_B_S = Rotation.from_euler("ZYX", config.R_B_S_euler_deg, degrees=True).as_matrix()
    if config.lever_arm_B is None:
        site = np.array(config.sensor_site_A) * np.array([1.0, 1.0, m])
        lever = R_A_B.T @ (com_A - site)
    else:
        lever = np.asarray(config.lever_arm_B, float)
    sensor_A = com_A - R_A_B @ lever
    return _Geometry(lt, ls, 0.08, lm, cluster, R_A_B, com_A, R_B_S, lever, sensor_A,
                     R_A_B @ R_B_S)


def _R_W_P(config: TwinConfig):
    """Subject frame P (x forward, y up, z right) in W: heading about the vertical."""
    h = config.heading_deg * _DEG
    fwd = np.array([np.cos(h), np.sin(h), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([fwd, up, np.cross(fwd, up)], axis=-1)


def _thigh_rotation(theta, abd, rot, m):
    """R_P_A from sagittal inclination θ (+ = hip flexion), abduction and internal
    rotation (radians, arrays): Rz(θ)·Rx(−m·abd)·Ry(m·rot), intrinsic."""
    ang = np.stack(np.broadcast_arrays(theta, -m * abd, m * rot), axis=-1)
    return Rotation.from_euler("ZXY", ang).as_matrix()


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
    sway: _Sway
    ext_frac: float        # extension (seat-off to standing) as a fraction of the rise

    @property
    def seat_off(self) -> float:
        return self.t_on + (1.0 - self.ext_frac) * self.rise


def _sts_params(config, geo, rng, rise, duration_extra, ext_frac):
    t_on = config.quiet_sit_s + rng.uniform(0.0, 0.3)
    dur = t_on + rise + config.quiet_stand_s + duration_extra
    dur = np.ceil(dur * config.point_rate) / config.point_rate
    beta = tuple(np.array([5.0 + rng.uniform(-2, 2), 15.0 + rng.uniform(-3, 3),
                           2.0 + rng.uniform(-1, 1)]) * _DEG)
    theta = tuple(np.array([92.0 + rng.uniform(-2, 2), -2.0 + rng.uniform(-0.5, 0.5),
                            3.0 + rng.uniform(-1, 1)]) * _DEG)
    abd = (rng.uniform(4, 8), rng.uniform(1, 3), -rng.uniform(1, 3))
    rot = (-rng.uniform(5, 10), -rng.uniform(1, 4), rng.uniform(2, 4))
    foot = np.array([1.2, 0.9, 0.0]) + np.append(rng.uniform(-0.02, 0.02, 2), 0.0)
    return _StsParams(t_on, rise, dur, beta, theta, abd, rot, foot,
                      _Sway(rng, 0.25, 0.0015), ext_frac)


def _sts_sagittal(p: _StsParams, geo: _Geometry, t):
    """Planar ankle-knee-hip chain with the foot on the floor, driven by minimum-jerk
    shank and thigh angle profiles: the shank leans forward during the flexion-momentum
    phase (onset to seat-off) and comes back during extension; the thigh rotates a
    little on the seat, then extends from seat-off to standing. Returns the hip and
    knee (forward, up) [m], the thigh inclination θ [rad] and the extension progress."""
    s1 = _mj((t - p.t_on) / (p.seat_off - p.t_on))
    s2 = _mj((t - p.seat_off) / (p.ext_frac * p.rise))
    b0, bm, b1 = p.beta
    beta = b0 + (bm - b0) * s1 + (b1 - bm) * s2
    th0, dth1, th1 = p.theta
    theta = th0 + dth1 * s1 + (th1 - th0 - dth1) * s2
    lt, ls, ha = geo.thigh_length, geo.shank_length, geo.ankle_height
    knee = np.stack([ls * np.sin(beta), ha + ls * np.cos(beta)], axis=-1)
    hip = knee + lt * np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    return hip, knee, theta, s2


def _sts_pose_fn(p: _StsParams, geo: _Geometry, config: TwinConfig):
    R_W_P = _R_W_P(config)
    m = config.mirror
    lateral = 0.0

    def pose(t):
        hip, _, theta, sz = _sts_sagittal(p, geo, t)
        ext = np.clip((t - p.seat_off) / (p.ext_frac * p.rise), 0.0, 1.0)
        abd = (p.abd[0] + (p.abd[1] - p.abd[0]) * sz + p.abd[2] * _bump(ext)) * _DEG
        rot = (p.rot[0] + (p.rot[1] - p.rot[0]) * sz + p.rot[2] * _bump(ext)) * _DEG
        rv, dp = p.sway(t)
        w = (0.3 + 0.7 * sz)[:, None]
        R = R_W_P @ Rotation.from_rotvec(w * rv).as_matrix() @ _thigh_rotation(theta, abd, rot, m)
        pos = (p.foot_W + hip[:, :1] * R_W_P[:, 0] + hip[:, 1:] * R_W_P[:, 1]
               + lateral * R_W_P[:, 2] + w * dp)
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
    R_W_P = _R_W_P(config)
    m = config.mirror
    jit = rng.uniform(-1.0, 1.0, 3)
    R_P_A = _thigh_rotation(np.array([(th + jit[0]) * _DEG]), np.array([(ab + jit[1]) * _DEG]),
                            np.array([(ro + jit[2]) * _DEG]), m)[0]
    base = np.array([1.2, 0.9, 0.0]) + hip[0] * R_W_P[:, 0] + hip[1] * R_W_P[:, 1]
    sway = _Sway(rng, 0.25 * sw, 0.0015 * sw)

    def pose(t):
        rv, dp = sway(t)
        R = R_W_P @ Rotation.from_rotvec(rv).as_matrix() @ R_P_A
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
    n_table = np.array([np.sin(config.table_tilt_deg * _DEG) * np.cos(az),
                        np.sin(config.table_tilt_deg * _DEG) * np.sin(az),
                        np.cos(config.table_tilt_deg * _DEG)])
    R_table = Rotation.align_vectors([n_table], [[0.0, 0.0, 1.0]])[0]
    place0 = np.array([0.6, 0.4, 0.75])

    def placement(face):
        yaw = Rotation.from_euler("z", rng.uniform(-180, 180), degrees=True)
        e_ax = _unit(np.append(rng.normal(size=2), 0.0))
        flat = Rotation.from_rotvec(e_ax * rng.uniform(0, config.table_face_error_deg) * _DEG)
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
        R = np.empty((t.size, 3, 3)); p = np.empty((t.size, 3))
        for kind, t0, t1, data in segs:
            sel = (t >= t0) & (t < t1)
            if not sel.any():
                continue
            tau = (t[sel] - t0) / (t1 - t0)
            if kind == "rest":
                R[sel] = data[0]; p[sel] = data[1]
            elif kind == "move":
                R1, p1, R2, p2 = data
                rv = Rotation.from_matrix(R1.T @ R2).as_rotvec()
                s = _mj(tau)[:, None]
                R[sel] = R1 @ Rotation.from_rotvec(s * rv).as_matrix()
                p[sel] = p1 + s * (p2 - p1) + 0.06 * _bump(tau)[:, None] * np.array([0, 0, 1.0])
            else:  # turn: 360° about the table normal, min-jerk plus a hand's ripple
                R1, p1, n, ripple = data
                phi = 2 * np.pi * _mj(tau) + ripple * _bump(tau) * np.sin(6 * np.pi * tau)
                R[sel] = Rotation.from_rotvec(phi[:, None] * n).as_matrix() @ R1
                p[sel] = p1 + 0.01 * _bump(tau)[:, None] * np.array([1.0, 0, 0])
        return R, p

    return pose


# ----------------------------------------------------------------------------- sensor

@dataclass
class _Unit:
    accel_zero_V: np.ndarray       # (3,)
    accel_sens: np.ndarray         # (3,) V/(m/s²), scale of each row
    accel_M: np.ndarray            # (3, 3) V/(m/s²): volts = zero + M f_S
    gyro_zero_V: np.ndarray
    gyro_sens: np.ndarray          # (3,) V/(rad/s)
    gyro_M: np.ndarray             # (3, 3) V/(rad/s)
    gyro_G: np.ndarray             # (3, 3) V/(m/s²): g-sensitivity
    accel_noise_V: np.ndarray      # (3,) V/√Hz
    gyro_noise_V: np.ndarray


def _perp(rng, u, size):
    """Random vector perpendicular to unit vector u with norm ``size``."""
    v = rng.normal(size=3)
    v -= v.dot(u) * u
    return _unit(v) * size


def _draw_unit(config: TwinConfig, rng) -> _Unit:
    g = config.g
    eye = np.eye(3)
    s_nom = config.accel_sensitivity_V_per_g / g
    a_s = s_nom * (1 + rng.uniform(-1, 1, 3) * config.accel_sensitivity_spread)
    a_z = config.accel_zero_V + rng.uniform(-1, 1, 3) * config.accel_zero_spread_g * \
        config.accel_sensitivity_V_per_g
    chips = [Rotation.from_rotvec(_unit(rng.normal(size=3)) *
                                  rng.uniform(0, config.accel_chip_misalignment_deg) * _DEG)
             for _ in range(2)]
    rows = []
    for i in range(3):
        u = chips[0 if i < 2 else 1].apply(eye[i])
        rows.append(a_s[i] * (u + _perp(rng, u, rng.uniform(0, config.accel_cross_axis))))
    a_M = np.array(rows)
    gs_nom = config.gyro_sensitivity_mV_per_dps * 1e-3 / _DEG
    g_s = gs_nom * (1 + rng.uniform(-1, 1, 3) * config.gyro_sensitivity_spread)
    g_z = config.gyro_zero_V + rng.uniform(-1, 1, 3) * config.gyro_zero_spread_dps * \
        config.gyro_sensitivity_mV_per_dps * 1e-3
    g_M = np.array([g_s[i] * _unit(eye[i] + _perp(rng, eye[i], np.tan(
        rng.uniform(0, config.gyro_misalignment_deg) * _DEG))) for i in range(3)])
    gsens = config.gyro_g_sensitivity_dps_per_g * _DEG / g          # (rad/s)/(m/s²)
    g_G = np.array([g_s[i] * gsens * _unit(rng.normal(size=3)) for i in range(3)])
    a_noise = config.accel_noise_ug_rtHz * 1e-6 * g * a_s
    g_noise = config.gyro_noise_dps_rtHz * _DEG * g_s
    return _Unit(a_z, a_s, a_M, g_z, g_s, g_M, g_G, a_noise, g_noise)


def _fine_factor(config):
    return int(np.ceil(config.fine_rate_min_hz / config.imu_rate))


def _imu_volts(config, unit, kin_fn, t_label, rng):
    """The six analog outputs [V] at IMU samples labelled t_label (true t_label − offset).

    ``kin_fn(t) -> (omega_S, f_S)`` gives the true signals at the sensor. Returns
    volts (N, 6) (accel then gyro, after ADC) and the gyro-saturation flag (N,).
    """
    dec = _fine_factor(config)
    fs_f = config.imu_rate * dec
    hf = 1.0 / fs_f
    n_warm = 40 * dec
    n = t_label.size
    j = np.arange(n * dec + n_warm) - n_warm
    t_f = t_label[0] - config.clock_offset_s + j * hf
    om, f = kin_fn(t_f)
    v = np.empty((t_f.size, 6))
    v[:, :3] = unit.accel_zero_V + f @ unit.accel_M.T
    v[:, 3:] = unit.gyro_zero_V + om @ unit.gyro_M.T + f @ unit.gyro_G.T
    dens = np.concatenate([unit.accel_noise_V, unit.gyro_noise_V])
    v += rng.normal(size=v.shape) * dens * np.sqrt(fs_f / 2.0)     # one-sided PSD = dens²
    for cols, fc in ((slice(0, 3), config.accel_bandwidth_hz), (slice(3, 6), config.gyro_bandwidth_hz)):
        a = np.exp(-2 * np.pi * fc * hf)
        b = np.array([(1 - a) / 2, (1 - a) / 2]); den = np.array([1.0, -a])
        zi = lfilter_zi(b, den)[:, None] * v[0, cols][None, :]
        v[:, cols] = lfilter(b, den, v[:, cols], axis=0, zi=zi)[0]
    v = v[n_warm::dec][:n]
    lo = np.array([config.accel_rails_V[0]] * 3 + [config.gyro_rails_V[0]] * 3)
    hi = np.array([config.accel_rails_V[1]] * 3 + [config.gyro_rails_V[1]] * 3)
    sat = (v <= lo) | (v >= hi)
    v = np.clip(v, lo, hi)
    v0, v1 = config.adc_range_V
    levels = 2 ** config.adc_bits
    lsb = (v1 - v0) / levels
    code = np.clip(np.round((v - v0) / lsb), 0, levels - 1)
    return v0 + code * lsb, sat[:, 3:].any(axis=1), sat[:, :3].any(axis=1)


# ----------------------------------------------------------------------------- markers

def _lab(config):
    """R_W_G: the optical lab frame G is W tilted by lab_tilt_deg about a horizontal axis."""
    az = config.lab_tilt_azimuth_deg * _DEG
    return _rot([np.cos(az), np.sin(az), 0.0], config.lab_tilt_deg * _DEG)


def _marker_noise(config, rng, shape):
    sd = np.full(3, config.marker_noise_m)
    sd[config.depth_axis] = config.marker_noise_depth_m
    return rng.normal(size=shape) * sd


def _dropouts(config, rng, n, m, long_gap=None):
    """Boolean (n, m) mask of missing samples: short runs, ~dropout_fraction per marker."""
    mask = np.zeros((n, m), bool)
    margin = int(round(0.3 * config.point_rate))
    target = int(round(config.dropout_fraction * n))
    for k in range(m):
        while mask[:, k].sum() < target and n > 2 * margin + config.dropout_max_run:
            run = int(rng.integers(1, config.dropout_max_run + 1))
            s = int(rng.integers(margin, n - margin - run))
            mask[s:s + run, k] = True
    if long_gap is not None:
        k, s, run = long_gap
        mask[s:s + run, k] = True
    return mask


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


def _times(config, duration):
    t_start = (config.first_frame - 1) / config.point_rate
    n_p = int(round(duration * config.point_rate))
    n_i = int(round(duration * config.imu_rate)) if config.imu_source == "c3d" else \
        int(np.floor(duration * config.imu_rate))
    return t_start, t_start + np.arange(n_p) / config.point_rate, \
        t_start + np.arange(n_i) / config.imu_rate


def _body_recording(config, geo, unit, name, kind, pose, duration, rng, with_anatomy,
                    long_gap=None):
    t_start, t_p, t_i = _times(config, duration)
    # the motion functions take time from the start of the recording
    pose_t = (lambda t: pose(t - t_start))
    R_W_G = _lab(config)
    R_G_W = R_W_G.T

    def sensor_signals(t):
        R, p, om, omd, acc = _kinematics(pose_t, t)
        f_A = _specific_force(R, acc, om, omd, geo.sensor_A, config.g)
        return om @ geo.R_A_S, f_A @ geo.R_A_S          # rows: R_S_A @ v

    volts, gsat, asat = _imu_volts(config, unit, sensor_signals, t_i, rng)
    # markers
    R, p = pose_t(t_p)
    pts_A = list(geo.cluster_A)
    labels = list(config.cluster_labels)
    if with_anatomy:
        pts_A += [geo.landmarks_A["GT"], geo.landmarks_A["LFE"], geo.landmarks_A["MFE"]]
        labels += [config.proximal_label, config.lateral_distal_label, config.medial_distal_label]
    pts_A = np.array(pts_A)
    pts_W = p[:, None, :] + np.einsum("nij,mj->nmi", R, pts_A)
    pts_G = pts_W @ R_G_W.T + _marker_noise(config, rng, pts_W.shape)
    mask = _dropouts(config, rng, t_p.size, 4, long_gap)
    pts_G[:, :4][mask] = np.nan
    rec = _Recording(name, kind, duration, pts_G, labels, volts, t_i, gsat, asat)
    # truth
    R, pc, om, omd, acc = _kinematics(pose_t, t_i)
    om_B = om @ geo.R_A_B
    f_B = _specific_force(R, acc, om, omd, geo.com_A, config.g) @ geo.R_A_B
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
        rec.meta["mean_up_in_B"] = [float(x) for x in _unit(up_B.mean(0))]
        rec.meta["mean_R_G_B"] = Rotation.from_matrix(R_G_B).mean().as_matrix().round(12).tolist()
    return rec


def _characterisation(config, unit, rng):
    segs, rests, duration, n_table = _char_protocol(config, rng)
    pose = _char_pose_fn(segs)
    t_start, t_p, t_i = _times(config, duration)
    pose_t = (lambda t: pose(t - t_start))

    def sensor_signals(t):
        R, p, om, omd, acc = _kinematics(pose_t, t)
        return om, _specific_force(R, acc, om, omd, np.zeros(3), config.g)

    volts, gsat, asat = _imu_volts(config, unit, sensor_signals, t_i, rng)
    rec = _Recording("characterisation", "characterisation", duration,
                     np.zeros((t_p.size, 0, 3)), [], volts, t_i, gsat, asat)
    R, _, om, _, _ = _kinematics(pose_t, t_i)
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


def _recordings(config, geo, unit, progress):
    yield _characterisation(config, unit, _rng(config, "characterisation"))
    for i, spec in enumerate(_POSES[:config.n_poses]):
        rng = _rng(config, f"pose_{i + 1}")
        rec = _body_recording(config, geo, unit, f"pose_{i + 1}", "pose",
                              _pose_fn(spec, config, rng), config.pose_duration_s, rng, True)
        rec.meta["description"] = spec[0]
        yield rec
    trials = [(f"sts_natural_{i + 1}", r) for i, r in enumerate(config.natural_rise_s)]
    trials += [(f"sts_fast_{i + 1}", r) for i, r in enumerate(config.fast_rise_s)]
    for name, rise in trials:
        rng = _rng(config, name)
        fast = name.startswith("sts_fast")
        ext = 0.7 if fast else 0.72 + rng.uniform(-0.02, 0.02)
        p = _sts_params(config, geo, rng, rise, rng.uniform(0.0, 0.3), ext)
        long_gap = None
        if name == "sts_natural_2" and config.long_gap_s > 0:
            run = int(round(config.long_gap_s * config.point_rate))
            long_gap = (1, int(round(p.seat_off * config.point_rate)), run)
        rec = _body_recording(config, geo, unit, name, "sts", _sts_pose_fn(p, geo, config),
                              p.duration, rng, False, long_gap)
        t_start = (config.first_frame - 1) / config.point_rate
        rec.meta.update({"movement_onset_s": t_start + p.t_on, "seat_off_s": t_start + p.seat_off,
                         "standing_s": t_start + p.t_on + p.rise, "rise_time_s": p.rise})
        rec.params = p
        yield rec


# ----------------------------------------------------------------------------- writing

def _say(progress, msg):
    if progress:
        print(f"imubio generate: {msg}", file=sys.stderr)


def _write_csv(path, header, rows, fmts):
    lines = [",".join(header)]
    fmt = ",".join(fmts)
    lines += [fmt % tuple(r) for r in rows.tolist()]
    path.write_text("\n".join(lines) + "\n")


def _write_recording(config, out, rec):
    from imubio.io import Trial, write_c3d
    written = []
    channels = list(config.accel_labels) + list(config.gyro_labels)
    n = rec.points.shape[0]
    with_analog = config.imu_source == "c3d"
    if rec.kind != "characterisation" or with_analog:
        trial = Trial(points=rec.points, point_labels=rec.point_labels, point_rate=config.point_rate,
                      analogs=rec.volts if with_analog else np.zeros((n, 0)),
                      analog_labels=channels if with_analog else [],
                      analog_units=["V"] * 6 if with_analog else [],
                      analog_rate=config.imu_rate if with_analog else config.point_rate,
                      first_frame=config.first_frame, manufacturer="imubio digital twin")
        written.append(write_c3d(out / f"{rec.name}.c3d", trial, units=config.point_units,
                                 overwrite=True))
    if not with_analog:
        path = out / f"{rec.name}_imu.csv"
        _write_csv(path, ["time_s"] + channels, np.column_stack([rec.t_imu, rec.volts]),
                   ["%.8f"] + ["%.7f"] * 6)
        written.append(path)
    if rec.truth_rows is not None:
        path = out / "truth" / f"{rec.name}.csv"
        _write_csv(path, ["time_s", "omega_B_x", "omega_B_y", "omega_B_z", "f_com_B_x",
                          "f_com_B_y", "f_com_B_z", "gyro_saturated"],
                   rec.truth_rows, ["%.8f"] + ["%.7e"] * 6 + ["%d"])
        written.append(path)
        path = out / "truth" / f"{rec.name}_pose.csv"
        _write_csv(path, ["time_s", "q_G_B_w", "q_G_B_x", "q_G_B_y", "q_G_B_z",
                          "p_com_G_x", "p_com_G_y", "p_com_G_z"],
                   rec.pose_rows, ["%.8f"] + ["%.9f"] * 4 + ["%.7f"] * 3)
        written.append(path)
    return written


def _toml_list(items):
    return "[" + ", ".join(items) + "]"


def _study_toml(config, geo, tape, names):
    q = lambda s: json.dumps(s)  # TOML basic strings share JSON's escapes for our labels
    csv = config.imu_source == "csv"

    def entry(name, has_c3d=True):
        if not csv:
            return q(f"{name}.c3d")
        parts = ([f"c3d = {q(name + '.c3d')}"] if has_c3d else []) + [f"csv = {q(name + '_imu.csv')}"]
        return "{ " + ", ".join(parts) + " }"

    lever = geo.lever_arm_B + tape
    lines = [
        "# Study file of the imubio digital twin (written by `python -m imubio generate`).",
        "# Paths are relative to this file. See data/README.md for what each file is.",
        f"name = {q(config.study_name)}",
        'ground_truth = "truth/truth.json"            # only for validation cells',
        "",
        "[segment]",
        f'name = "{config.side} thigh"',
        f"side = {q(config.side)}",
        f"cluster = {_toml_list(q(x) for x in config.cluster_labels)}",
        f"proximal = {q(config.proximal_label)}",
        f"lateral_distal = {q(config.lateral_distal_label)}",
        f"medial_distal = {q(config.medial_distal_label)}",
        f"com_fraction = {config.com_fraction!r}",
        "",
        "[imu]",
        f"source = {q(config.imu_source)}",
        'units = "V"',
        f"accel_channels = {_toml_list(q(x) for x in config.accel_labels)}",
        f"gyro_channels = {_toml_list(q(x) for x in config.gyro_labels)}",
        'accel_model = "ADXL203"',
        'gyro_model = "ADXRS150"',
        f"lever_arm_B = {_toml_list(f'{x:.3f}' for x in lever)}   # sensor → COM in B [m], tape-measured",
    ]
    if csv:
        lines.append('csv_time_column = "time_s"')
    lines += [
        "",
        "[characterisation]",
        f"files = [{entry('characterisation', has_c3d=False)}]",
        "turn_angle_deg = 360.0",
        "",
        "[poses]",
        f"files = {_toml_list(entry(n) for n in names['pose'])}",
        "",
        "[sit_to_stand]",
        f"files = {_toml_list(entry(n) for n in names['sts'])}",
        "",
        "[filters]",
        "# marker_cutoff_hz = 6.0   # leave out: the notebooks choose it by residual analysis",
        "max_gap_s = 0.1",
    ]
    return "\n".join(lines) + "\n"


def _truth(config, geo, unit, tape, recs):
    g = config.g

    def mat(a):
        return np.asarray(a, float).round(15).tolist()

    def vec(a):
        return [float(x) for x in np.asarray(a, float).ravel()]

    def misalign(M):
        return vec(np.degrees(np.arccos(np.clip(np.abs(np.diag(M)) / np.linalg.norm(M, axis=1), -1, 1))))

    tau_a = 1 / (2 * np.pi * config.accel_bandwidth_hz)
    tau_g = 1 / (2 * np.pi * config.gyro_bandwidth_hz)
    R_W_G = _lab(config)
    trials = {r.name: r.meta for r in recs}
    return {
        "seed": config.seed,
        "generator": "imubio.simulate.generate with TwinConfig(); see data/README.md",
        "g_m_s2": g,
        "gravity_G": vec(R_W_G.T @ np.array([0, 0, -g])),
        "lab_tilt_deg": config.lab_tilt_deg,
        "R_W_G": mat(R_W_G),
        "R_B_S": mat(geo.R_B_S),
        "R_B_S_euler_ZYX_deg": list(config.R_B_S_euler_deg),
        "lever_arm_B_true_m": vec(geo.lever_arm_B),
        "lever_arm_B_study_m": vec(np.round(geo.lever_arm_B + tape, 3)),
        "imu_clock_offset_s": config.clock_offset_s,
        "imu_clock_offset_definition": (
            "IMU sample k, labelled analog_time[k] (or the CSV time_s[k]), was taken at true "
            "time analog_time[k] - imu_clock_offset_s: the IMU lags the optical clock by the offset"),
        "delay_accel_s": config.clock_offset_s + tau_a,
        "delay_gyro_s": config.clock_offset_s + tau_g,
        "com_fraction": config.com_fraction,
        "side": config.side,
        "accelerometer": {
            "model": "ADXL203",
            "zero_V": vec(unit.accel_zero_V),
            "sensitivity_V_per_m_s2": vec(unit.accel_sens),
            "sensitivity_V_per_g": vec(unit.accel_sens * g),
            "matrix_V_per_m_s2": mat(unit.accel_M),
            "matrix_definition": "volts = zero_V + matrix @ f_S (f_S specific force in S, m/s2)",
            "axis_misalignment_deg": misalign(unit.accel_M),
            "noise_density_V_rtHz": vec(unit.accel_noise_V),
            "noise_density_ug_rtHz": config.accel_noise_ug_rtHz,
            "bandwidth_hz": config.accel_bandwidth_hz,
            "rails_V": list(config.accel_rails_V),
        },
        "gyroscope": {
            "model": "ADXRS150",
            "zero_V": vec(unit.gyro_zero_V),
            "sensitivity_V_per_rad_s": vec(unit.gyro_sens),
            "sensitivity_mV_per_deg_s": vec(unit.gyro_sens * 1e3 * _DEG),
            "matrix_V_per_rad_s": mat(unit.gyro_M),
            "g_sensitivity_V_per_m_s2": mat(unit.gyro_G),
            "matrix_definition": ("volts = zero_V + matrix @ omega_S + g_sensitivity @ f_S "
                                  "(omega_S rad/s, f_S m/s2, both in S)"),
            "axis_misalignment_deg": misalign(unit.gyro_M),
            "noise_density_V_rtHz": vec(unit.gyro_noise_V),
            "noise_density_deg_s_rtHz": config.gyro_noise_dps_rtHz,
            "bandwidth_hz": config.gyro_bandwidth_hz,
            "rails_V": list(config.gyro_rails_V),
        },
        "adc": {"bits": config.adc_bits, "range_V": list(config.adc_range_V),
                "lsb_V": (config.adc_range_V[1] - config.adc_range_V[0]) / 2 ** config.adc_bits},
        "rates_hz": {"point": config.point_rate, "imu": config.imu_rate,
                     "imu_source": config.imu_source},
        "marker_noise_m": {"per_axis": config.marker_noise_m, "depth": config.marker_noise_depth_m,
                           "depth_axis": config.depth_axis},
        "cluster_in_B_m": mat((geo.cluster_A - geo.com_A) @ geo.R_A_B),
        "anatomical_in_B_m": {k: vec(geo.R_A_B.T @ (v - geo.com_A)) for k, v in geo.landmarks_A.items()},
        "trials": trials,
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()},
    }


# ----------------------------------------------------------------------------- public

#: First line of every study file the twin writes; marks a folder as the twin's own.
_TWIN_STUDY_HEADER = "# Study file of the imubio digital twin"


def _check_writable_twin_folder(out: Path) -> None:
    """Refuse to write into a folder of someone's files (anything but a twin dataset)."""
    if not out.exists() or not any(out.iterdir()):
        return
    study = out / "study.toml"
    if study.is_file() and study.read_text(encoding="utf-8", errors="replace").startswith(_TWIN_STUDY_HEADER):
        return
    raise ImubioError(f"{out} already holds files that imubio generate did not write; refusing to "
                      "overwrite them. Give an empty or new folder with --out")


def generate(out_dir, config: TwinConfig = TwinConfig(), progress: bool = True) -> list[Path]:
    """Simulate the whole study and write it to ``out_dir`` (byte-identical on rerun).

    Parameters
    ----------
    out_dir : path-like
        Output folder (created if missing). A folder that already holds files is written
        into only when it is a twin dataset itself (its ``study.toml`` was written by this
        function): a lab's own data are never overwritten.
    config : TwinConfig
        The twin's knobs; the default builds the committed ``data/``.
    progress : bool
        Print one short line per file written to stderr.

    Returns
    -------
    list of Path
        The files written, in the order written.

    Examples
    --------
    >>> import tempfile, tomllib
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     files = generate(tmp, TwinConfig.small(), progress=False)
    ...     study = tomllib.loads((Path(tmp) / "study.toml").read_text())
    >>> study["sit_to_stand"]["files"]
    ['sts_natural_1.c3d', 'sts_fast_1.c3d']
    """
    out = Path(out_dir)
    _check_writable_twin_folder(out)
    (out / "truth").mkdir(parents=True, exist_ok=True)
    geo = _geometry(config)
    unit = _draw_unit(config, _rng(config, "sensor unit"))
    tape = _rng(config, "tape measure").normal(size=3) * config.tape_error_sd_m
    written: list[Path] = []
    recs = []
    names = {"pose": [], "sts": []}
    for rec in _recordings(config, geo, unit, progress):
        for path in _write_recording(config, out, rec):
            written.append(path)
            _say(progress, f"wrote {path}")
        if rec.kind in names:
            names[rec.kind].append(rec.name)
        rec.points = rec.volts = None          # keep only what the README and truth need
        recs.append(rec)
    truth = _truth(config, geo, unit, tape, recs)
    path = out / "truth" / "truth.json"
    path.write_text(json.dumps(truth, indent=1, sort_keys=True) + "\n")
    written.append(path); _say(progress, f"wrote {path}")
    path = out / "study.toml"
    path.write_text(_study_toml(config, geo, tape, names))
    written.append(path); _say(progress, f"wrote {path}")
    if config.figure:
        path = _figure(config, geo, recs, out)
        written.append(path); _say(progress, f"wrote {path}")
    if config.readme:
        path = out / "README.md"
        path.write_text(_readme(config, truth, recs, written, out))
        written.append(path); _say(progress, f"wrote {path}")
    return written


def _figure(config, geo, recs, out):
    """Thigh angle, angular velocity and COM trajectory of the sit-to-stand trials."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    try:
        from imubio import figures
        figures.apply_style()
    except ImportError:  # pragma: no cover
        figures = None
    sts = [r for r in recs if r.kind == "sts"]
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.2), sharex=True)
    for k, rec in enumerate(sts):
        p = rec.params
        t = rec.truth_rows[:, 0] - rec.meta["movement_onset_s"]
        fast = rec.name.startswith("sts_fast")
        style = dict(color="#c0392b" if fast else "#1f4e79", alpha=1.0 if k in (0, len(sts) - 1) else 0.45,
                     label=rec.name)
        tt = rec.truth_rows[:, 0] - (config.first_frame - 1) / config.point_rate
        _, _, theta, _ = _sts_sagittal(p, geo, tt)
        axes[0].plot(t, 90.0 - np.degrees(theta), **style)
        w = np.degrees(np.linalg.norm(rec.truth_rows[:, 1:4], axis=1))
        axes[1].plot(t, w, **style)
        tp = rec.pose_rows[:, 0] - rec.meta["movement_onset_s"]
        R_W_P = _R_W_P(config)
        com = rec.pose_rows[:, 5:8] @ _lab(config).T
        fwd = (com - com[0]) @ R_W_P[:, 0]
        up = (com - com[0]) @ R_W_P[:, 1]
        axes[2].plot(tp, 100 * fwd, ls="-", **style)
        axes[2].plot(tp, 100 * up, ls="--", **{**style, "label": None})
    ref = sts[0]
    p = ref.params
    edges = [-p.t_on, 0.0, p.seat_off - p.t_on, p.rise, ref.duration - p.t_on]
    names = ["quiet sitting", "flexion\nmomentum", "extension\n(after seat-off)", "quiet standing"]
    for ax in axes:
        for i in range(4):
            ax.axvspan(edges[i], edges[i + 1], color=["#f2f2f2", "#e3ecf5", "#f5e9e3", "#f2f2f2"][i], lw=0)
        ax.axvline(p.seat_off - p.t_on, color="k", lw=0.6, ls=":")
    for i in range(4):
        axes[0].text(0.5 * (edges[i] + edges[i + 1]), 1.03 + 0.13 * (i % 2), names[i].replace("\n", " "),
                     ha="center", va="bottom", fontsize=7, transform=axes[0].get_xaxis_transform())
    axes[1].axhline(150, color="k", lw=0.6, ls="--")
    axes[1].text(edges[0] + 0.1, 153, "gyro range ±150 °/s", fontsize=7)
    axes[0].set_ylabel("thigh elevation\nabove horizontal [°]")
    axes[1].set_ylabel("|ω_B| [°/s]")
    axes[2].set_ylabel("thigh COM from start [cm]\n(— forward, - - up)")
    axes[2].set_xlabel(f"time from movement onset [s] (phases of {ref.name})")
    axes[0].set_ylim(-5, 105)
    axes[1].legend(loc="upper right", ncol=2)
    fig.suptitle("Digital twin: simulated sit-to-stand of the right thigh (ground truth)")
    if figures is not None:
        return figures.save(fig, "sts_motion", folder=out, formats=("png",))[0]
    path = out / "sts_motion.png"  # pragma: no cover
    fig.savefig(path, metadata={"Software": None}); plt.close(fig)
    return path


# ----------------------------------------------------------------------------- README

def _readme(config, truth, recs, written, out):
    """data/README.md: provenance of every file and every parameter (generated)."""
    acc, gyr = truth["accelerometer"], truth["gyroscope"]
    f3 = lambda v, k=4: "(" + ", ".join(f"{x:.{k}f}" for x in v) + ")"
    rows = []
    for path in written:
        rel = path.relative_to(out).as_posix()
        size = path.stat().st_size
        if rel.endswith(".c3d"):
            what = "C3D: markers (mm, lab frame G) and the six IMU channels (V)"
            if rel.startswith("characterisation"):
                what = "C3D, analog only: the six IMU channels (V), no markers"
            if config.imu_source == "csv":
                what = "C3D: markers only (mm, lab frame G)"
        elif rel.endswith("_imu.csv"):
            what = "IMU CSV: `time_s` and the six channels (V)"
        elif rel.endswith("_pose.csv"):
            what = "truth at point times: q_G_B (w,x,y,z), thigh COM in G [m]"
        elif rel.startswith("truth/") and rel.endswith(".csv"):
            what = "truth at IMU samples: omega_B [rad/s], f_com_B [m/s²], gyro_saturated"
        elif rel.endswith("truth.json"):
            what = "true parameters: sensor unit, R_B_S, lever arm, clock offset, delays, per-trial metadata"
        elif rel == "study.toml":
            what = "the study file the notebooks read"
        else:
            what = "figure: simulated sit-to-stand (below)"
        rows.append(f"| `{rel}` | {size / 1024:.0f} KiB | {what} |")
    trials = truth["trials"]
    trial_rows = []
    for rec in recs:
        m = trials[rec.name]
        if rec.kind == "sts":
            trial_rows.append(
                f"| `{rec.name}` | {m['duration_s']:.2f} | {m['movement_onset_s']:.2f} | "
                f"{m['seat_off_s']:.2f} | {m['standing_s']:.2f} | {m['rise_time_s']:.2f} | "
                f"{m['peak_omega_deg_s']:.1f} | {m['n_gyro_saturated']} |")
    poses = [f"| `{r.name}` | {r.meta['description']} | {f3(r.meta['mean_up_in_B'], 3)} |"
             for r in recs if r.kind == "pose"]
    char = trials["characterisation"]
    rests = "; ".join(f"{r['name']} {r['start_s']:.1f}–{r['stop_s']:.1f} s" for r in char["rests"])
    turns = "; ".join(f"{t['start_s']:.1f}–{t['stop_s']:.1f} s" for t in char["turns"])
    R_B_S = np.array(truth["R_B_S"])
    eul = truth["R_B_S_euler_ZYX_deg"]
    lt = truth["lever_arm_B_true_m"]; ls = truth["lever_arm_B_study_m"]
    figure = "![simulated sit-to-stand](sts_motion.png)\n" if config.figure else ""
    csv_note = ("" if config.imu_source == "c3d" else
                f"\nThe IMU is logged apart from the optical system: one CSV per recording at "
                f"{config.imu_rate:g} Hz with a `time_s` column on the C3D's time base.\n")
    return f"""# data/ — the digital twin of Kamnik et al.

**Everything in this folder is simulated.** The paper's recordings are not public, so
`imubio.simulate` builds a faithful model of the experiment and writes the files a lab
would have: C3D files with optical markers and the inertial sensor's six analog outputs,
a study file, and — for validation only — the ground truth. The notebooks read the C3D
files and `study.toml` exactly as they would read a user's; only cells marked as
validation against the twin open `truth/`.

Regenerate byte for byte (seed {config.seed}, fixed in `TwinConfig`):

```
.venv/bin/python -m imubio generate --out data
```
{csv_note}
## Files

| file | size | what |
| --- | --- | --- |
{chr(10).join(rows)}

Channel labels: accelerometer {", ".join(config.accel_labels)}, gyroscope
{", ".join(config.gyro_labels)} (unit `V`, after the C3D's scale and offset). Markers:
cluster {", ".join(config.cluster_labels)} (rigid plate on the lateral thigh), anatomical
{config.proximal_label} (greater trochanter), {config.lateral_distal_label} and
{config.medial_distal_label} (lateral and medial femoral epicondyles), present in the
poses only — as in most labs, the sit-to-stand trials carry the cluster alone.

## Measurement sets (the paper's Section 3)

1. `characterisation` — the sensor alone on a table whose surface is tilted
   {config.table_tilt_deg}° from level (each placement adds up to
   {config.table_face_error_deg}° for the housing's face), six orientations (each axis up and
   down), then three slow 360° hand turns about the table normal with z, x and y up in turn,
   each between rests; transitions by hand. Peak rate {char['peak_omega_deg_s']:.0f} °/s (no
   saturation). Rests: {rests}. Turns: {turns}.
2. Five static thigh poses (markers and IMU), {config.pose_duration_s:g} s each, with postural sway
   of a few tenths of a degree. Mean "up" direction in B:

| recording | pose | up in B |
| --- | --- | --- |
{chr(10).join(poses)}

3. Sit-to-stand: quiet sitting, flexion-momentum phase (hip moves forward, trunk lean),
   seat-off, extension, quiet standing. Times on the C3D time base [s]:

| trial | duration | onset | seat-off | standing | rise time | peak \\|ω_B\\| [°/s] | saturated gyro samples |
| --- | --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(trial_rows)}

{figure}
The figure shows the truth of every sit-to-stand trial against time from movement onset:
thigh elevation above the horizontal, the magnitude of the thigh's angular velocity
(dashed: the gyro's ±150 °/s range; the fast trial exceeds it and its gyro clips), and
the thigh COM's forward and upward displacement, with the phases of `{recs[[r.kind for r in recs].index('sts')].name}` shaded.

## The model and its parameters

| quantity | value | source |
| --- | --- | --- |
| subject | male, {config.subject_height_m} m, {config.subject_mass_kg:g} kg, right thigh | the paper (subject DK) |
| thigh / shank length | {0.4222 * config.subject_height_m / 1.741:.4f} m / {0.4340 * config.subject_height_m / 1.741:.4f} m | de Leva (1996) male, scaled from 1.741 m stature |
| thigh frame B, COM | B from GT, LFE, MFE; COM = GT + {config.com_fraction}·(K − GT) | ISB (Wu et al. 2002) axes as in the study's marker definition; de Leva (1996) fraction |
| sit-to-stand kinematics | minimum-jerk shank and thigh angle profiles driving a planar ankle–knee–hip chain with the foot on the floor (shank leans 10° forward during flexion momentum; thigh extends from ≈ 92° to ≈ 3° from vertical between seat-off and standing, over 0.72 of the rise, 0.7 in the fast trial); out-of-plane abduction 1–8° and axial rotation 1–10°; postural sway ≈ 0.25° and 1.5 mm | smooth multi-joint model (DESIGN.md) |
| rise times | natural {", ".join(f"{x:g}" for x in config.natural_rise_s)} s, fast {", ".join(f"{x:g}" for x in config.fast_rise_s)} s | DESIGN.md (natural 1.5–2.2 s, fast ≈ 0.9 s) |
| point rate, IMU rate | {config.point_rate:g} Hz, {config.imu_rate:g} Hz | the paper (IMU 500 Hz); Optotrak typical 100 Hz |
| marker noise | σ = {config.marker_noise_m * 1e3:g} mm per axis, {config.marker_noise_depth_m * 1e3:g} mm along lab axis {"xyz"[config.depth_axis]} (camera depth), white | Optotrak 3020 RMS accuracy (NDI) |
| marker dropouts | {config.dropout_fraction:.0%} of cluster-marker samples in runs of 1–{config.dropout_max_run} frames, plus one {config.long_gap_s:g} s gap of {config.cluster_labels[1]} in `sts_natural_2` | typical line-of-sight losses |
| lab frame tilt | {config.lab_tilt_deg}° about the horizontal axis at azimuth {config.lab_tilt_azimuth_deg:g}° | DESIGN.md; gravity in G is `gravity_G` in truth.json |
| ADXL203 sensitivity | {config.accel_sensitivity_V_per_g * 1e3:g} mV/g ± {config.accel_sensitivity_spread:.0%} (uniform) | ADXL203 datasheet (960–1040 mV/g at Vs = 5 V) |
| ADXL203 zero-g output | {config.accel_zero_V} V ± {config.accel_zero_spread_g * 1e3:g} mg | datasheet (2.4–2.6 V) |
| ADXL203 noise density | {config.accel_noise_ug_rtHz:g} µg/√Hz, white | datasheet |
| ADXL203 bandwidth | single pole, {config.accel_bandwidth_hz:g} Hz (delay {1e3 / (2 * np.pi * config.accel_bandwidth_hz):.2f} ms) | datasheet C_X, C_Y choice |
| ADXL203 cross-axis, mounting | ≤ {config.accel_cross_axis:.1%} cross-axis per axis, chip mounting ≤ {config.accel_chip_misalignment_deg}° | datasheet; assembly tolerance |
| ADXL203 output rails | {config.accel_rails_V[0]}–{config.accel_rails_V[1]} V | datasheet output swing (assumed 0.1 V from the supply) |
| ADXRS150 sensitivity | {config.gyro_sensitivity_mV_per_dps} mV/(°/s) ± {config.gyro_sensitivity_spread:.0%} | ADXRS150 datasheet (11.25–13.75) |
| ADXRS150 null | {config.gyro_zero_V} V ± {config.gyro_zero_spread_dps:g} °/s | datasheet (2.3–2.7 V) |
| ADXRS150 noise density | {config.gyro_noise_dps_rtHz} (°/s)/√Hz, white | datasheet |
| ADXRS150 bandwidth | single pole, {config.gyro_bandwidth_hz:g} Hz (delay {1e3 / (2 * np.pi * config.gyro_bandwidth_hz):.2f} ms) | datasheet C_OUT choice |
| ADXRS150 misalignment | board mounting ≤ {config.gyro_misalignment_deg}° per axis | assembly tolerance |
| ADXRS150 g-sensitivity | {config.gyro_g_sensitivity_dps_per_g} (°/s)/g, random direction per gyro | datasheet |
| ADXRS150 output rails | {config.gyro_rails_V[0]}–{config.gyro_rails_V[1]} V (about ±180 °/s) | datasheet rate-out swing |
| ADC | {config.adc_bits} bit over {config.adc_range_V[0]:g}–{config.adc_range_V[1]:g} V, no dither | the paper's acquisition (assumed range) |
| clock offset | {config.clock_offset_s * 1e3:g} ms (the IMU lags the optical clock) | DESIGN.md ("a few ms") |
| gravity | {config.g} m/s² | the library's default `g` |

Spreads are half-widths of uniform draws, made once per unit with the seed. The signal
chain on a fine grid of {config.imu_rate * _fine_factor(config):g} Hz aligned with the
IMU's true sample instants: volts = zero + M·signal (+ gyro g-sensitivity · specific
force) + white noise at the datasheet density → single-pole low-pass → clip at the
rails → sample at {config.imu_rate:g} Hz → {config.adc_bits}-bit ADC. Motion derivatives
are 5-point central differences of the analytic motion with a 0.2 ms step.

## The true values of this unit and this mounting (`truth/truth.json`)

- R_B_S = intrinsic ZYX Euler angles {f3(eul, 1)}° =
  `{np.array2string(R_B_S, precision=4, suppress_small=True, separator=", ").replace(chr(10), "")}`
- lever arm sensor → COM in B: true {f3(lt)} m (|r| = {np.linalg.norm(lt) * 100:.1f} cm);
  study file (tape, a few mm off): {f3(ls, 3)} m
- clock offset {truth['imu_clock_offset_s'] * 1e3:.2f} ms; total delay behind true time: accelerometer
  {truth['delay_accel_s'] * 1e3:.2f} ms, gyroscope {truth['delay_gyro_s'] * 1e3:.2f} ms
- accelerometer zero {f3(acc['zero_V'])} V, sensitivity {f3(acc['sensitivity_V_per_g'])} V/g,
  axis misalignment {f3(acc['axis_misalignment_deg'], 2)}°
- gyroscope zero {f3(gyr['zero_V'])} V, sensitivity {f3(gyr['sensitivity_mV_per_deg_s'], 3)} mV/(°/s),
  axis misalignment {f3(gyr['axis_misalignment_deg'], 2)}°

## Ground-truth definitions

- `truth/<trial>.csv`, one row per IMU sample: `time_s` is the C3D's analog time (the
  optical clock is the reference, so this is true time); `omega_B_*` the true angular
  velocity of B relative to the world, in B [rad/s]; `f_com_B_*` the true specific force
  (a − g_vec, true gravity) of the thigh COM, in B [m/s²] — what an ideal, lag-free,
  calibrated sensor at the COM would read at `time_s`; `gyro_saturated` is 1 where IMU
  sample k has a gyro channel at its rail.
- `truth/<trial>_pose.csv`, one row per marker frame: `q_G_B` (scalar first) and the COM
  in the lab frame G [m].
- `truth.json`: `imu_clock_offset_s` — IMU sample k, labelled t_k, was taken at true
  time t_k − offset; `delay_*_s` = offset + 1/(2π f₋₃dB); sensor matrices map SI in S to
  volts (`volts = zero_V + matrix @ signal`); `R_B_S`; lever arms; per-trial metadata.

## Not modelled

Soft-tissue artefact (cluster and anatomical markers are rigid with the femur), sensor
temperature drift and 1/f noise, the few millimetres between the two accelerometer
chips (one sensor point), marker crosstalk and reflections.
"""
