"""The static chain's steps on the trials' values (04): the saturation guard and one delay over the trials.

The guard band kept out of the metrics around a saturated sample (:func:`saturation_guard_s`), a
saturated stretch bridged before filtering, the trials paired by name, and the gyro's delay behind
the markers over every trial (:func:`estimate_delay`); they take values, not the study. Importable
from :mod:`imubio.chains.pipeline`, as notebook 04 calls them.
"""

from __future__ import annotations

import warnings

import numpy as np

from imubio import signals
from imubio.chains import checks
from imubio.contract import ImuTrial, SegmentTrial
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError, StudyError
from imubio.study.recordings import common_rate

#: Shortest guard band either side of a saturated sample, left out of the metrics too [s];
#: the band widens to one period of the low-pass cut-off, over which the filter smears.
SATURATION_GUARD_S = 0.05


# ------------------------------------------------------------ 04 sit-to-stand comparison
def _bridge(x: np.ndarray, flagged: np.ndarray) -> np.ndarray:
    """``x`` (N, K) with flagged samples replaced by linear interpolation between neighbours."""
    if not flagged.any() or flagged.all():
        return x
    k = np.arange(len(x))
    out = x.copy()
    for j in range(x.shape[1]):
        out[flagged, j] = np.interp(k[flagged], k[~flagged], x[~flagged, j])
    return out


def saturation_guard_s(cutoff_hz: float) -> float:
    """Guard band either side of a saturated sample that stays out of the metrics [s].

    ``max(SATURATION_GUARD_S, 1 / cutoff_hz)``: one period of the low-pass cut-off, over
    which the filter smears a clipped stretch, and never less than 0.05 s.
    """
    return max(SATURATION_GUARD_S, 1.0 / cutoff_hz)


def _paired(marker_trials: dict[str, SegmentTrial], imu_trials: dict[str, ImuTrial]):
    """``(name, markers, imu)`` for every trial, matched by name (never by position)."""
    if set(marker_trials) != set(imu_trials):
        raise StudyError(f"marker trials {sorted(marker_trials)} and IMU trials {sorted(imu_trials)} "
                         "differ; every sit-to-stand trial needs both")
    return [(name, marker_trials[name], imu_trials[name]) for name in imu_trials]


def estimate_delay(marker_trials: dict[str, SegmentTrial], imu_trials: dict[str, ImuTrial],
                   max_delay_s: float = 0.05) -> float:
    """One delay of the gyro behind the markers over all trials [s] (04).

    The delay is the clock offset between the systems plus the gyro's analog-filter
    lag: ``omega_gyro(t) ≈ omega_markers(t − delay)``. Saturated samples sit out, and so do
    trials whose gyro does not follow their markers (:func:`checks.gyro_follows_markers`) or
    whose files look like another trial's (:func:`checks.mispaired_trials`), each with a warning.
    """
    fs = common_rate([ik.fs for ik in imu_trials.values()], "sit-to-stand recordings")
    window = f"the delay search window ±filters.max_delay_s = ±{max_delay_s:g} s"
    pairs, longest, disagree = {}, 0.0, []
    for name, mk, ik in _paired(marker_trials, imu_trials):
        x = signals.resample(mk.time, mk.omega_B, ik.time)
        y = np.where(ik.excluded[:, None], np.nan, ik.omega_B)
        overlap = int((np.isfinite(x).all(1) & np.isfinite(y).all(1)).sum())
        longest = max(longest, len(ik.time) / fs)
        if overlap < 2 * max_delay_s * fs + 10:
            why = (f"{window} needs more than {2 * max_delay_s:g} s" if len(ik.time) < 2 * max_delay_s * fs + 10
                   else "too few to estimate a delay")
            warnings.warn(f"trial {name!r}: only {overlap} IMU samples ({overlap / fs:.3g} s) overlap "
                          f"usable marker data, {why}; it sits out of the delay estimate",
                          DegenerateGeometryWarning, stacklevel=2)
            continue
        if checks.gyro_follows_markers(name, x, y):
            pairs[name] = (x, y)
        else:
            disagree.append(name)
    if not pairs and disagree:
        raise DegenerateInputError(
            f"IMU and marker data overlap in time in {len(disagree)} sit-to-stand trial(s) ({', '.join(disagree)}), "
            "but in none does the gyro follow the markers (the warnings say by how much), so no delay "
            "can be estimated. Likely: the IMU is on another segment than the markers' (two units "
            "exchanged), the calibration is another unit's (characterisation.calibration, imu.sensor_id), "
            f"the clocks differ by more than ±filters.max_delay_s = {max_delay_s:g} s, the cluster "
            "labels are exchanged, or the trials' IMU files are paired with other trials' markers "
            "(sit_to_stand.files)")
    if not pairs:
        if 2 * max_delay_s + 10 / fs > longest:
            raise StudyError(f"{window} is longer than the trials allow (the longest is "
                             f"{longest:.3g} s); the delay between the systems is a few ms: set "
                             "filters.max_delay_s to a fraction of a second (default 0.05 s)")
        raise DegenerateInputError("no sit-to-stand trial has IMU and marker data overlapping in "
                                   "time; check the files' clocks and the cluster markers' gaps")
    if max_delay_s * fs < 2:
        raise StudyError(f"{window} is under 2 IMU samples at {fs:g} Hz; set filters.max_delay_s "
                         "to at least a few samples (default 0.05 s)")
    for name in checks.mispaired_trials(pairs, fs, max_delay_s):  # warned of; left out while others remain
        del pairs[name]
    try:
        return signals.estimate_lag_multi(list(pairs.values()), fs, max_lag_s=max_delay_s)
    except DegenerateInputError as err:
        if "edge" not in str(err):
            raise
        raise DegenerateInputError(
            f"the gyro-against-marker correlation peaks at the edge of {window}: the delay is "
            "larger than that (raise filters.max_delay_s in the study file), or gyro and marker "
            "ω do not match (check the IMU channels and the trials' clocks)") from None
