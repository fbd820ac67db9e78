"""Marker clusters and segment frames.

The first dimension of every array is time; positions are in metres in the lab
frame G (z up) unless a name says otherwise; a missing marker sample is NaN.
Frames: M is a technical marker cluster's frame (defined by its reference
configuration), B the anatomical segment frame (the thigh, see
:func:`segment_frame`).

One module a job, their public names re-exported here (``from imubio import markers;
markers.fit_cluster(...)``):

- :mod:`~imubio.markers.clusters` — a cluster's reference shape and its rigid fit, frame by frame;
- :mod:`~imubio.markers.segment_frames` — thigh, shank, foot and pelvis frames from landmarks, and
  a left/right-consistent cluster frame;
- :mod:`~imubio.markers.gaps` — short gaps filled, the fraction missing per marker;
- :mod:`~imubio.markers.rigidity` — how rigid a cluster stays (pair distances, rigid-fit misfit).
"""

from imubio.markers.clusters import ClusterFit, cluster_reference, fit_cluster
from imubio.markers.gaps import fill_gaps, gap_fraction
from imubio.markers.rigidity import pair_distance_ranges, rigid_fit_rms
from imubio.markers.segment_frames import (
    EXACT_AXES,
    cluster_frame,
    foot_frame,
    pelvis_frame,
    segment_frame,
    shank_frame,
)

__all__ = [
    "ClusterFit",
    "fit_cluster",
    "cluster_reference",
    "segment_frame",
    "fill_gaps",
    "gap_fraction",
    "pair_distance_ranges",
    "rigid_fit_rms",
    "cluster_frame",
    "foot_frame",
    "shank_frame",
    "pelvis_frame",
    "EXACT_AXES",
]
