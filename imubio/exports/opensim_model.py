"""A small OpenSim model for a session's sensors, its default pose the calibration pose.

OpenSense's ``IMUPlacer`` places each IMU on its body by comparing the calibration file's
orientation with the body's orientation **in the model's default pose**. The export's columns
are already the segment frames B (ISB axes, which are the bodies' axes here), so a model whose
default pose is the calibration pose gets each IMU placed on its body with no offset.

The model (:func:`write_session_model`) holds the bodies the sensors are on and the ones
between them: ``pelvis`` (on a free joint to ground, locked unless a sensor is on it, its
translations always locked), per side ``femur_<s>`` (hip), ``tibia_<s>`` (knee) and ``calcn_<s>``
(ankle) down to the deepest body with a sensor. Each joint turns by the ISB joint coordinate
system (:mod:`imubio.joints`): a CustomJoint rotating about the proximal body's z, the floating
x′ and the distal body's y″, with each axis' sign chosen so the coordinates are the clinical
angles of :func:`imubio.joints.joint_angles` (``knee_flexion_r``, ``hip_adduction_l``, …) in
radians. Segment lengths are nominal (0.4 m femur and tibia): orientation IK does not use them.

Needs the optional ``opensim`` package (``pip install .[opensim]``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from imubio.joints import ANGLE_NAMES

__all__ = ["MODEL_BODIES", "joint_coordinates", "write_session_model"]

#: The bodies the model knows, each with its parent and the joint to it (None: ground).
MODEL_BODIES = {"pelvis": (None, None)}
for _s in "rl":
    MODEL_BODIES.update({f"femur_{_s}": ("pelvis", "hip"), f"tibia_{_s}": (f"femur_{_s}", "knee"),
                         f"calcn_{_s}": (f"tibia_{_s}", "ankle")})
#: Where each joint sits in its parent body [m] (the right side; z negated on the left).
_JOINT_IN_PARENT = {"hip": (0.0, -0.07, 0.08), "knee": (0.0, -0.40, 0.0), "ankle": (0.0, -0.40, 0.0)}
#: The sign of each JCS axis (z, x′, y″) that makes the coordinate the clinical angle, right side
#: (imubio.joints: the knee's flexion is −α; on the left β and γ change sign).
_AXIS_SIGNS = {"hip": (1.0, 1.0, 1.0), "knee": (-1.0, 1.0, 1.0), "ankle": (1.0, 1.0, 1.0)}


def _side(body: str) -> str:
    return "right" if body.endswith("_r") else "left"


def joint_coordinates(joint: str, body: str, R_P_C: np.ndarray) -> dict[str, float]:
    """The model's coordinates [rad] of ``joint`` (proximal frame P → child ``body``'s frame C) for
    the relative rotation ``R_P_C`` (3, 3): the ISB angles (``ZXY``) with the axes' signs."""
    alpha, beta, gamma = Rotation.from_matrix(R_P_C).as_euler("ZXY")
    m = 1.0 if _side(body) == "right" else -1.0
    signs = np.multiply(_AXIS_SIGNS[joint], (1.0, m, m))
    suffix = body[-1]
    return {f"{joint}_{angle}_{suffix}": float(s * a)
            for angle, s, a in zip(ANGLE_NAMES[joint], signs, (alpha, beta, gamma), strict=True)}


def _bodies_needed(bodies: set[str]) -> list[str]:
    """The sensors' bodies and every body between them and the pelvis, parents first."""
    needed = {"pelvis"}
    for body in bodies:
        while body is not None:
            needed.add(body)
            body = MODEL_BODIES[body][0]
    return [b for b in MODEL_BODIES if b in needed]


def _custom_joint(osim, name: str, joint: str, parent, child, body: str):
    """A CustomJoint turning about z, x′, y″ (signed as :data:`_AXIS_SIGNS`), no translation."""
    m = 1.0 if _side(body) == "right" else -1.0
    sz, sx, sy = np.multiply(_AXIS_SIGNS[joint], (1.0, m, m))
    transform = osim.SpatialTransform()
    names = [f"{joint}_{angle}_{body[-1]}" for angle in ANGLE_NAMES[joint]]
    for k, (axis, coordinate) in enumerate(zip(((0, 0, sz), (sx, 0, 0), (0, sy, 0)), names, strict=True)):
        ta = transform.updTransformAxis(k)
        ta.append_coordinates(coordinate)
        ta.set_axis(osim.Vec3(*axis))
        ta.set_function(osim.LinearFunction())     # set_*: a copy (setFunction would take ownership)
    for k, axis in zip(range(3, 6), ((1, 0, 0), (0, 1, 0), (0, 0, 1)), strict=True):
        ta = transform.updTransformAxis(k)
        ta.set_axis(osim.Vec3(*axis))
        ta.set_function(osim.Constant(0.0))
    x, y, z = _JOINT_IN_PARENT[joint]
    where = osim.Vec3(x, y, z if _side(body) == "right" else -z)
    return osim.CustomJoint(name, parent, where, osim.Vec3(0), child, osim.Vec3(0), osim.Vec3(0), transform)


def write_session_model(path: str | Path, R_O_B: dict[str, np.ndarray], name: str = "imubio_session") -> Path:
    """Write a model with the sensors' bodies, its default pose the given body orientations.

    Parameters
    ----------
    path : path
        The ``.osim`` file to write (must not exist).
    R_O_B : dict of str → ndarray, shape (3, 3)
        Body name (:data:`MODEL_BODIES`) → its orientation in OpenSim's ground in the
        calibration pose (after the heading turn of the setup files). A body without one
        takes its parent's (its joint at zero); the pelvis without one is upright.
    name : str
        The model's name.

    Returns
    -------
    Path

    Raises
    ------
    KeyError
        A body that :data:`MODEL_BODIES` does not hold (the caller says so in words).
    """
    import opensim as osim  # OpenSim is an optional extra

    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path}: exists; refusing to overwrite it")
    order = _bodies_needed(set(R_O_B))
    pose = {"pelvis": np.asarray(R_O_B.get("pelvis", np.eye(3)), float)}
    model = osim.Model()
    model.setName(name)
    bodies = {}
    for body in order:
        bodies[body] = osim.Body(body, 5.0, osim.Vec3(0, -0.17, 0), osim.Inertia(0.05, 0.02, 0.05))
        model.addBody(bodies[body])
    free = osim.FreeJoint("ground_pelvis", model.getGround(), osim.Vec3(0, 0.9, 0), osim.Vec3(0),
                          bodies["pelvis"], osim.Vec3(0), osim.Vec3(0))
    model.addJoint(free)
    # the pelvis turns only when a sensor is on it (else nothing would fix it); never translates
    tilt = Rotation.from_matrix(pose["pelvis"]).as_euler("XYZ")
    for k in range(6):
        coordinate = free.upd_coordinates(k)
        coordinate.setName(("pelvis_list", "pelvis_rotation", "pelvis_tilt", "pelvis_tx", "pelvis_ty",
                            "pelvis_tz")[k])
        if k < 3:
            coordinate.setDefaultValue(float(tilt[k]))
        coordinate.setDefaultLocked(k >= 3 or "pelvis" not in R_O_B)
    for body in order[1:]:
        parent, joint = MODEL_BODIES[body]
        pose[body] = np.asarray(R_O_B.get(body, pose[parent]), float)
        custom = _custom_joint(osim, f"{joint}_{body[-1]}", joint, bodies[parent], bodies[body], body)
        model.addJoint(custom)
        values = joint_coordinates(joint, body, pose[parent].T @ pose[body])
        for k in range(3):
            coordinate = custom.upd_coordinates(k)
            coordinate.setDefaultValue(values[coordinate.getName()])
            coordinate.setRangeMin(-np.pi)
            coordinate.setRangeMax(np.pi)
    model.finalizeConnections()
    model.printToXML(str(path))
    return path
