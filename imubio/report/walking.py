"""A walk with a foot IMU against shoe markers (notebook 05's gaitmap part), per foot.

Each function takes the feet's chain results (aligned from motion, one study a foot, keyed by
side) and gives one table or mask of the report: the swing phases from a lab's stride events,
R_B_S and the lag with the turn from the vendor's own foot frame, the shoe markers' rigidity.
"""

import numpy as np
import pandas as pd

from imubio import markers, rotations
from imubio.study.recordings import load_markers

#: gaitmap's stride-event columns: toe-off and initial contact, in IMU samples
TOE_OFF, INITIAL_CONTACT = "tc", "ic"


def swing_masks(results: dict, events: pd.DataFrame, trial: str = "walking") -> dict[str, np.ndarray]:
    """Each foot's swing phases (toe-off to initial contact) as a bool mask on the samples of its
    comparison in ``trial``. ``events`` has a ``foot`` column naming the side and the two event
    columns in IMU samples (gaitmap's layout), converted here by the IMU's own rate."""
    masks = {}
    for side, result in results.items():
        strides, rate = events[events["foot"] == side], result.imu[trial].fs
        masks[side] = result.comparisons[trial].imu_window(strides[TOE_OFF] / rate,
                                                           strides[INITIAL_CONTACT] / rate)
    return masks


def alignment_table(results: dict, R_F_vendor: np.ndarray, trial: str = "walking") -> pd.DataFrame:
    """Each foot's alignment table (R_B_S, lag, predicted error) with the angle of R_B_S from the
    vendor's foot frame ``R_F_vendor`` (its axes as rows in the segment frame), in degrees: how far
    the anatomical frame the markers give sits from the frame the IMU file was written in."""
    table = pd.concat([r.alignment_table() for r in results.values()], keys=list(results), names=["foot"])
    turns = [rotations.rotation_angle(r.alignments[trial].R_B_S @ R_F_vendor.T) for r in results.values()]
    table["from a quarter turn [°]"] = np.degrees(turns)
    return table


def shoe_rigidity(results: dict, swing: dict[str, np.ndarray], trial: str = "walking"):
    """How rigid each foot's markers are: the inter-marker distance ranges over the recording
    (a table, ``foot`` level first) and the rigid fit's RMS [mm] per foot — its median over the
    walk (``walk``), over the swing phases (``swing``) and its 95th percentile (``p95``)."""
    pairs, fit_mm = {}, {}
    for side, result in results.items():
        labels = list(result.study.segment.cluster)
        recording = next(t for t in result.study.trials if t.name == trial)
        shoe = load_markers(recording).markers(labels)
        pairs[side] = markers.pair_distance_ranges(shoe, labels)
        rms_mm = result.segments[trial].fit_rms * 1e3
        fit_mm[side] = {"walk": float(np.median(rms_mm)), "swing": float(np.median(rms_mm[swing[side]])),
                        "p95": float(np.percentile(rms_mm, 95))}
    return pd.concat(pairs, names=["foot", ""]), fit_mm
