"""A whole session as one OpenSense folder: every sensor in one file per trial, headings agreed.

``imubio export SESSION --to opensim`` on a study listing ``[[sensors]]`` calls
:func:`export_session`, which writes into one folder (docs/opensim.md):

- per trial ``<trial>.trc`` (the markers, as a one-sensor export writes it),
  ``<trial>_orientations.sto`` — every sensor's segment from its IMU, one column each named
  ``<body>_imu`` after its ``segment.opensim_body`` — and ``<trial>_markers_orientations.sto``,
  the same segments from the markers. All on **one clock**: the optical frames of the trial
  (each IMU orientation, its lag removed, resampled onto them by a quaternion spline);
- ``calibration_orientations.sto``: one row, every sensor's segment averaged over the
  calibration pose, the first trial's still start (:func:`imubio.chains.joint_imu.still_start`);
- ``imuPlacer_setup.xml`` and per trial ``<trial>_imuIK_setup.xml``;
- per joint and trial ``<joint>_<trial>_angles.mot``: the joint's ISB angles from the IMUs and
  from the markers [°] (:func:`imubio.chains.joint_imu.compare_joint_trial`);
- ``model.osim`` when ``opensim`` is installed (:mod:`imubio.exports.opensim_model`), its default pose
  the calibration pose.

**Headings.** Each 6-D filter has a heading of its own. ``heading="markers"`` (the default when
the markers give every segment's frame at the still start) turns each sensor's IMU segment about
the vertical so that over the trial's still start its heading is its markers' (as notebook 09
does for the distal segment): the IMU file is then in the lab's heading, like the TRC and the
markers' file. ``heading="base"`` (no markers needed) turns each joint's distal segment so its
medio-lateral axis is parallel to the proximal one's over the still start (notebook 09's
``parallel_axes``), from the base sensor outwards; the file then has the base filter's heading.

Either way the files' heading is **not** OpenSim's: one turn per file about the vertical,
which puts the base segment's forward direction (up × its medio-lateral axis z_B, horizontal
whether the segment is upright or flexed) along OpenSim's x at the still start, is written
into the setup files' ``sensor_to_opensim_rotations`` (``0 −θ 0``), which both ``IMUPlacer``
and ``IMUInverseKinematicsTool`` apply. OpenSense's own heading correction (``base_imu_label``)
is not used: OpenSim 4.6 applies it in the placer only, never in IK.

Modules by role, their public names re-exported here:

- :mod:`~imubio.exports.opensense_session.orientations` — every sensor's segment in O for a
  trial, headings agreed (:func:`session_orientations`, :class:`SessionTrial`);
- :mod:`~imubio.exports.opensense_session.agreement` — how far the IMUs are from the markers,
  and the warning;
- :mod:`~imubio.exports.opensense_session.export` — the folder written (:func:`export_session`).
"""

from imubio.exports.opensense_session.agreement import AGREEMENT_WARN_DEG, agreement
from imubio.exports.opensense_session.export import (
    CALIBRATION,
    MODEL,
    PLACED_MODEL,
    PLACER_SETUP,
    export_session,
)
from imubio.exports.opensense_session.orientations import (
    HEADINGS,
    SessionTrial,
    heading_base,
    session_columns,
    session_orientations,
)

__all__ = ["HEADINGS", "SessionTrial", "session_columns", "heading_base", "session_orientations",
           "export_session", "agreement", "AGREEMENT_WARN_DEG", "PLACER_SETUP", "CALIBRATION", "MODEL",
           "PLACED_MODEL"]
