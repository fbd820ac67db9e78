"""The twin's body: motion primitives, rigid-body kinematics and the subject's thigh.

Frames (``docs/frames.md``): ``W`` is the twin's true world frame (z exactly up, gravity
``(0, 0, -g)``); ``A`` the thigh's anatomical frame (origin hip joint centre, x anterior,
y from knee to hip, z to the subject's right); ``D`` the subject's frame, the direction
the subject faces (x forward, y up, z right). The other twin modules use the names below.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from imubio.joints import joint_rotation
from imubio.markers import segment_frame, shank_frame
from imubio.twin.config import TwinConfig

#: Radians per degree.
DEG = np.pi / 180.0


def min_jerk(tau):
    """Minimum-jerk position profile 10τ³ − 15τ⁴ + 6τ⁵ on [0, 1], 0 before, 1 after."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)


def smooth_bump(tau):
    """Smooth bump sin³(πτ) on [0, 1] (zero value, slope and curvature at both ends)."""
    tau = np.clip(tau, 0.0, 1.0)
    return np.sin(np.pi * tau) ** 3


def unit_vectors(v):
    """``v`` divided by its norm along the last axis (one vector or (..., 3))."""
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _skew_vee(M):
    """Axial vector of the antisymmetric part of (…, 3, 3)."""
    K = 0.5 * (M - np.swapaxes(M, -1, -2))
    return np.stack([K[..., 2, 1], K[..., 0, 2], K[..., 1, 0]], axis=-1)


class Sway:
    """Postural sway: sums of slow sinusoids (0.1–0.7 Hz), smooth and differentiable."""

    def __init__(self, rng: np.random.Generator, rot_deg: float, pos_m: float):
        self.f = rng.uniform(0.1, 0.7, size=(2, 3, 3))
        self.ph = rng.uniform(0, 2 * np.pi, size=(2, 3, 3))
        self.amp = np.array([rot_deg * DEG, pos_m]) / np.sqrt(3.0)

    def __call__(self, t):
        arg = 2 * np.pi * self.f[None] * t[:, None, None, None] + self.ph[None]
        s = np.sin(arg).sum(axis=-1) * self.amp[None, :, None] / np.sqrt(1.5)
        return s[:, 0], s[:, 1]   # rotation vector [rad], translation [m], each (N, 3)


_D1 = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0
_D2 = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0


def rigid_body_kinematics(pose, t, h=2.0e-4, chunk=40000):
    """Rigid-body kinematics of ``pose(t) -> (R_W_X (N,3,3), p_W (N,3))`` at times t.

    Returns R_W_X, p_W, omega_X (in X, rad/s), omega_dot_X (rad/s²) and the
    acceleration of X's origin in W (m/s²), by 5-point central differences.
    ``omega_dot`` uses Ω̇ = asym(Rᵀ R̈) since Ṙᵀ Ṙ is symmetric.
    """
    t = np.asarray(t, float)
    n = t.size
    R0, p0 = np.empty((n, 3, 3)), np.empty((n, 3))
    om, omd, acc = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    for s in range(0, n, chunk):
        tt = t[s:s + chunk]
        Rs, ps = zip(*(pose(tt + k * h) for k in (-2, -1, 0, 1, 2)), strict=True)
        Rs, ps = np.stack(Rs), np.stack(ps)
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


def specific_force_at(R_W_X, acc_W, om, omd, r_X, g):
    """Specific force at body point r_X (in X): Rᵀ(a − g_vec) + ω̇×r + ω×(ω×r), in X."""
    g_W = np.array([0.0, 0.0, -g])
    f = np.einsum("nji,nj->ni", R_W_X, acc_W - g_W)
    r = np.broadcast_to(np.asarray(r_X, float), f.shape)
    return f + np.cross(omd, r) + np.cross(om, np.cross(om, r))



@dataclass
class Geometry:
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


def geometry(config: TwinConfig) -> Geometry:
    """The subject's thigh for ``config``: de Leva (1996) lengths scaled to the stature,
    landmarks, marker cluster, segment frame B and COM (as :func:`imubio.markers.segment_frame`
    builds them from the landmarks), sensor mounting ``R_B_S`` and lever arm."""
    prop = config.proportions                         # de Leva (1996), by sex
    scale = config.subject_height_m / prop["stature"]
    lt = prop["thigh"] * scale                        # thigh: hip to knee joint centre
    ls = prop["shank"] * scale                        # shank: knee to lateral malleolus
    m = config.mirror
    lm = {"GT": np.array([-0.010, -0.015, 0.085 * m]),
          "LFE": np.array([-0.005, -lt, 0.048 * m]),
          "MFE": np.array([-0.005, -lt, -0.047 * m])}
    # rigid plate on the lateral thigh, 55 % down, normal lateral and 17° anterior
    centre = np.array([0.012, -0.24, 0.095 * m])
    normal = unit_vectors([0.3, 0.0, m])
    e1 = unit_vectors(np.cross(normal, [0.0, 1.0, 0.0]))
    e2 = np.cross(normal, e1)
    ang = np.array([15.0, 105.0, 200.0, 290.0]) * DEG
    rad = np.array([0.060, 0.072, 0.055, 0.078])
    cluster = (centre + 0.008 * normal
               + rad[:, None] * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2))
    # B and its COM exactly as the study's marker definition builds them
    R_A_B, com_A = segment_frame(lm["GT"], lm["LFE"], lm["MFE"], config.side,
                                 com_fraction=config.com_fraction)
    R_B_S = Rotation.from_euler("ZYX", config.R_B_S_euler_deg, degrees=True).as_matrix()
    if config.lever_arm_B is None:
        site = np.array(config.sensor_site_A) * np.array([1.0, 1.0, m])
        lever = R_A_B.T @ (com_A - site)
    else:
        lever = np.asarray(config.lever_arm_B, float)
    sensor_A = com_A - R_A_B @ lever
    return Geometry(lt, ls, 0.08, lm, cluster, R_A_B, com_A, R_B_S, lever, sensor_A,
                     R_A_B @ R_B_S)


def subject_frame(config: TwinConfig):
    """``R_W_D``: the subject's frame D (x forward, y up, z right) in W, turned by the heading."""
    h = config.heading_deg * DEG
    fwd = np.array([np.cos(h), np.sin(h), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([fwd, up, np.cross(fwd, up)], axis=-1)


def thigh_rotation(theta, abd, rot, m):
    """``R_D_A`` from sagittal inclination θ (+ = hip flexion), abduction and internal
    rotation (radians, arrays): Rz(θ)·Rx(−m·abd)·Ry(m·rot), intrinsic."""
    ang = np.stack(np.broadcast_arrays(theta, -m * abd, m * rot), axis=-1)
    return Rotation.from_euler("ZXY", ang).as_matrix()


# ----------------------------------------------------------------------------- the shank
# (only with TwinConfig.shank). K is the shank's anatomical frame: origin the knee joint
# centre, axes those of A when the knee is straight (x anterior, y from ankle to knee, z to
# the subject's right). The shank hangs from the thigh's knee: R_A_K is the knee's JCS
# rotation (imubio.joints.joint_rotation) of the angles the protocol gives.

def shank_geometry(config: TwinConfig, geo: Geometry) -> Geometry:
    """The shank's landmarks, cluster and sensor in K, and its study frame B (ISB tibia,
    :func:`imubio.markers.shank_frame`); the thigh's fields are reused with A read as K."""

    ls, m = geo.shank_length, config.mirror
    lm = {"LM": np.array([-0.008, -ls, 0.034 * m]), "MM": np.array([0.004, -ls + 0.012, -0.036 * m]),
          "LTC": np.array([-0.002, -0.025, 0.042 * m]), "MTC": np.array([0.0, -0.025, -0.043 * m])}
    centre = np.array([0.015, -0.17, 0.058 * m])       # plate on the lateral shank, 40 % down
    normal = unit_vectors([0.4, 0.0, m])
    e1 = unit_vectors(np.cross(normal, [0.0, 1.0, 0.0]))
    e2 = np.cross(normal, e1)
    ang = np.array([30.0, 120.0, 215.0, 300.0]) * DEG
    rad = np.array([0.048, 0.060, 0.045, 0.064])
    cluster = (centre + 0.008 * normal
               + rad[:, None] * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2))
    R_K_B, im = shank_frame(lm["LM"], lm["MM"], lm["LTC"], lm["MTC"], config.side)
    ic = 0.5 * (lm["LTC"] + lm["MTC"])
    com_K = ic + config.shank_com_fraction * (im - ic)
    R_B_S = Rotation.from_euler("ZYX", config.shank_R_B_S_euler_deg, degrees=True).as_matrix()
    site = np.array(config.shank_sensor_site_K) * np.array([1.0, 1.0, m])
    lever = R_K_B.T @ (com_K - site)
    return Geometry(geo.thigh_length, ls, geo.ankle_height, lm, cluster, R_K_B, com_K, R_B_S,
                     lever, site, R_K_B @ R_B_S)


def knee_centre_A(geo: Geometry) -> np.ndarray:
    """The knee joint centre in the thigh's frame A (between the epicondyles)."""
    return np.array([-0.005, -geo.thigh_length, 0.0])


def shank_pose_fn(thigh_pose, knee_deg, geo: Geometry, config: TwinConfig):
    """Shank pose ``t -> (R_W_K, p_W_K)`` hanging from ``thigh_pose`` at the knee, the knee's
    JCS angles ``knee_deg(t) -> (N, 3)`` [°] (flexion, adduction, internal rotation)."""

    knee = knee_centre_A(geo)

    def pose(t):
        R_W_A, p_W_A = thigh_pose(t)
        R_A_K = joint_rotation(knee_deg(t), "knee", config.side)
        return R_W_A @ R_A_K, p_W_A + R_W_A @ knee

    return pose
