"""The sensor-to-segment rotation R_B_S: the paper's eq. 1–5, from static poses or from motion.

Two modules, their public names re-exported here (``from imubio import alignment;
alignment.fit_rotation(...)``):

- :mod:`~imubio.alignment.from_poses` — :func:`fit_rotation`, the least-squares rotation between
  paired directions (eq. 1–5) with Markley's covariance, and :func:`fit_rotation_and_vertical`,
  the same with the lab's true vertical fitted too;
- :mod:`~imubio.alignment.from_motion` — :func:`align_from_motion`: R_B_S, the lag and the gyro
  offset from angular velocities measured both ways, with a block-sandwich uncertainty.

Both share one batched proper-rotation SVD with the marker cluster fit
(:func:`imubio.rotations.proper_rotation_svd`).
"""

from imubio.alignment.from_motion import MotionAlignment, align_from_motion
from imubio.alignment.from_poses import RotationFit, fit_rotation, fit_rotation_and_vertical

__all__ = ["RotationFit", "fit_rotation", "fit_rotation_and_vertical", "MotionAlignment",
           "align_from_motion"]
