"""The paper's outlook: segment orientation and position from the IMU alone.

Three modules by role, their public names re-exported here (``from imubio import
orientation; orientation.outlook(result)``):

- :mod:`~imubio.chains.orientation.filters` — orientation filters (VQF, Madgwick's) and the
  start Madgwick's 9-D filter needs;
- :mod:`~imubio.chains.orientation.scoring` — BROAD's error metric (error angles, heading
  offset, RMSE), its published numbers and its trials;
- :mod:`~imubio.chains.orientation.strapdown` — segment inclination, strapdown integration and
  the outlook on a study's sit-to-stand trials.

Frames: S the sensor, B the segment, E a filter's earth frame (z up; ENU with a
magnetometer), G the lab, L the level lab frame (``docs/frames.md``).
"""

from imubio.chains.orientation.filters import Q_ENU_NWU, initial_nwu, orientation_madgwick, orientation_vqf
from imubio.chains.orientation.scoring import (
    BROAD_FOLDER,
    BROAD_MADGWICK_GAIN,
    BROAD_PUBLISHED,
    BROAD_TRIALS,
    BroadTrial,
    broad_estimates,
    broad_published,
    broad_scores,
    error_angles,
    heading_offset,
    load_broad,
    orientation_rmse,
    remove_heading_offset,
)
from imubio.chains.orientation.strapdown import (
    OutlookTrial,
    Strapdown,
    level_frame,
    outlook,
    outlook_by_gravity,
    outlook_table,
    outlook_trial,
    sagittal_inclination_deg,
    strapdown_position,
    up_in_segment,
)

__all__ = [
    "orientation_vqf", "orientation_madgwick", "initial_nwu", "Q_ENU_NWU",
    "error_angles", "heading_offset", "remove_heading_offset", "orientation_rmse",
    "BroadTrial", "load_broad", "BROAD_FOLDER", "BROAD_TRIALS", "BROAD_PUBLISHED", "BROAD_MADGWICK_GAIN",
    "broad_estimates", "broad_scores", "broad_published",
    "up_in_segment", "sagittal_inclination_deg", "Strapdown", "strapdown_position", "level_frame",
    "OutlookTrial", "outlook_trial", "outlook", "outlook_by_gravity", "outlook_table",
]
