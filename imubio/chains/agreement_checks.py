"""Checks that a study's trials agree as its other trials do (the chain calls them;
:mod:`imubio.chains.checks` holds the others).

The gyro follows the markers in a trial (:func:`gyro_follows_markers`), no trial's ω disagrees far
beyond the others' (:func:`trial_agreement`), and no trial's files look like another trial's
(:func:`mispaired_trials`, from each trial's own lag). Importable from :mod:`imubio.chains.checks` too.
"""

from __future__ import annotations

import warnings

import numpy as np

from imubio.errors import DataQualityWarning, DegenerateInputError, number_text
from imubio.signals import estimate_lag_multi

#: A trial's ω RMSE above this fraction of the marker ω's RMS is flagged (the twin: ~3 %).
MAX_RELATIVE_RMSE = 0.25
#: A trial's ω RMSE this many times the median of the study's other trials is flagged.
RMSE_OUTLIER_FACTOR = 4.0
#: ... and only when it is also above this [°/s] (several °/s is ordinary noise and delay).
RMSE_OUTLIER_FLOOR_DPS = 3.0


def _disagreement(omega_imu: np.ndarray, omega_markers: np.ndarray) -> tuple[float, float]:
    """RMS of the difference and RMS of the marker ω [input unit], over finite samples."""
    both = np.isfinite(omega_imu).all(1) & np.isfinite(omega_markers).all(1)
    a, b = omega_imu[both], omega_markers[both]
    if not both.any():
        return np.nan, np.nan
    return float(np.sqrt(np.mean((a - b) ** 2))), float(np.sqrt(np.mean(b ** 2)))


def gyro_follows_markers(name: str, omega_markers_B: np.ndarray, omega_gyro_B: np.ndarray) -> bool:
    """False, with a warning, when a trial's gyro does not follow its markers at all.

    Before the delay is known: the RMS difference at zero delay above half the marker
    ω's RMS (a delay of a few ms leaves a few per cent). Such a trial would pull the
    delay estimate of every other trial to the edge of its window.

    Parameters
    ----------
    omega_markers_B, omega_gyro_B : ndarray, shape (N, 3) — on the same samples [rad/s]

    Warns
    -----
    DataQualityWarning
    """
    rmse, size = _disagreement(np.degrees(omega_gyro_B), np.degrees(omega_markers_B))
    if np.isfinite(rmse) and rmse > RMSE_OUTLIER_FLOOR_DPS and rmse > 2 * MAX_RELATIVE_RMSE * size:
        warnings.warn(f"trial {name!r}: the gyro does not follow the markers (ω differs by "
                      f"{number_text(rmse, 3)} °/s RMS on a motion of {number_text(size, 3)} °/s); it sits out "
                      "of the delay estimate. A gyro channel may be dead, sign-flipped or wired to "
                      "another axis in this trial (check its IMU channels), or its IMU file is "
                      "another trial's (check its entry in sit_to_stand.files)", DataQualityWarning,
                      stacklevel=3)
        return False
    return True


def trial_agreement(comparisons: dict) -> None:
    """Warn of trials whose gyro-against-marker ω disagree far beyond noise.

    Per trial, over the samples that enter the metrics and all three axes: the RMSE of
    gyro against marker ω is flagged when it is above ``RMSE_OUTLIER_FLOOR_DPS`` and
    either above ``MAX_RELATIVE_RMSE`` of the marker ω's own RMS (the gyro does not
    follow the motion) or above ``RMSE_OUTLIER_FACTOR`` times the median of the study's
    other trials.

    Parameters
    ----------
    comparisons : dict of str → pipeline.TrialComparison

    Warns
    -----
    DataQualityWarning
        Names the trial, its RMSE, the motion's size and the other trials' median.
    """
    rows = {}
    for name, c in comparisons.items():
        _, imu, mark, _ = next(iter(c.pairs()))  # ω in °/s
        rows[name] = _disagreement(imu, mark)
    for name, (rmse, size) in rows.items():
        others = [r for n, (r, _) in rows.items() if n != name]
        typical = float(np.median(others)) if others else np.nan
        poor = rmse > MAX_RELATIVE_RMSE * size or (others and rmse > RMSE_OUTLIER_FACTOR * typical)
        if rmse > RMSE_OUTLIER_FLOOR_DPS and poor:
            than = f"; the study's other trials: median {number_text(typical, 2)} °/s" if others else ""
            warnings.warn(
                f"trial {name!r}: gyro and marker ω disagree by {number_text(rmse, 3)} °/s RMS, "
                f"{100 * rmse / size:.0f} % of the motion's {number_text(size, 3)} °/s{than}. A gyro "
                "channel may be dead, sign-flipped or wired to another axis in this trial, or "
                "the trial is not a sit-to-stand; check its IMU channels before using its numbers",
                DataQualityWarning, stacklevel=3)


#: A trial's own lag this far [s] from the trials' median, or beyond ``filters.max_delay_s`` by
#: this much, marks its files as another trial's (the twin's trials scatter by under 1 ms about
#: the median; two rises paired across trials lie 80 ms and more from it).
DRAG_FLOOR_S = 0.010
#: The gyro's peak |ω| off the markers' by more than this fraction (the twin: under 3 %).
PEAK_RATIO_OFF = 0.25
#: The search for a trial's own lag spans this many times ``filters.max_delay_s``, and at least
#: :data:`OWN_LAG_MIN_S` [s]: a mispaired trial's lies outside the study's window (the twin's:
#: 81–166 ms), and a wider one finds spurious peaks in a trial with little motion left.
OWN_LAG_SPAN, OWN_LAG_MIN_S = 4.0, 0.2
#: A trial's own lag counts only when its usable peak |ω| is this fraction of the trials' median:
#: a fast rise whose saturated stretch is left out keeps 11 °/s of 117 (the twin), too little
#: motion to place its lag within 10 ms.
OWN_LAG_MOTION = 0.25


def _own_lag_s(x: np.ndarray, y: np.ndarray, fs: float, window_s: float) -> float:
    """A trial's own lag of ``y`` behind ``x`` [s]; NaN when none within ±``window_s``."""
    try:
        return float(estimate_lag_multi([(x, y)], fs, max_lag_s=window_s))
    except DegenerateInputError:
        return float("nan")


def _peak_ratio(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Peak |ω| of the markers ``x`` and of the gyro ``y`` [°/s], over the samples both have."""
    both = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
    if not both.any():
        return np.nan, np.nan
    return tuple(float(np.degrees(np.linalg.norm(v[both], axis=1).max())) for v in (x, y))


def mispaired_trials(pairs: dict, fs: float, max_delay_s: float) -> list[str]:
    """The trials whose IMU and marker files look like two recordings, each named in a warning.

    A trial paired with another trial's IMU file follows its markers well enough at zero delay
    (two rises of one subject look alike) but drags the study's pooled delay. Its own lag,
    estimated alone over a wider window than the study's, lies far from the other trials'
    (more than :data:`DRAG_FLOOR_S` from their median, with three trials or more whose usable
    motion places a lag, :data:`OWN_LAG_MOTION`) or lies outside ``±filters.max_delay_s`` by
    as much, or its gyro's peak |ω| differs from its markers' by more than :data:`PEAK_RATIO_OFF`.

    Parameters
    ----------
    pairs : dict of str → (ndarray, ndarray), each shape (N, 3)
        Per trial, marker ω_B on the IMU's samples and gyro ω_B (NaN: left out) [rad/s].
    fs : float — the IMU rate [Hz]
    max_delay_s : float — ``filters.max_delay_s`` [s]

    Returns
    -------
    list of str
        The trials to leave out of the delay; empty when every trial is suspect (then the
        gyro's scale, not the pairing, is the likelier fault, and the warning says so).

    Warns
    -----
    DataQualityWarning
        Names each suspect trial, its own lag and peaks against the others'.
    """
    lengths = [len(x) / fs for x, _ in pairs.values()]
    if not lengths:
        return []
    window = min(max(OWN_LAG_SPAN * max_delay_s, OWN_LAG_MIN_S), 0.25 * min(lengths))
    peaks = {n: _peak_ratio(x, y) for n, (x, y) in pairs.items()}
    moving = OWN_LAG_MOTION * np.nanmedian([px for px, _ in peaks.values()])
    own = {n: _own_lag_s(x, y, fs, max(window, max_delay_s)) for n, (x, y) in pairs.items()
           if peaks[n][0] >= moving}
    finite = [v for v in own.values() if np.isfinite(v)]
    typical = float(np.median(finite)) if finite else np.nan
    suspect = {}
    for name in pairs:
        lag = own.get(name, 0.0)  # not measured: not suspect by its lag
        outside = not np.isfinite(lag) or abs(lag) > max_delay_s + DRAG_FLOOR_S
        far = outside or (len(finite) >= 3 and abs(lag - typical) > DRAG_FLOOR_S)
        px, py = peaks[name]
        off = np.isfinite(px) and px > 0 and abs(py / px - 1.0) > PEAK_RATIO_OFF
        if far or off:
            suspect[name] = far, off
    for name in suspect:
        lag = ("not measured (too little motion)" if name not in own else f"no lag within ±{window * 1e3:.0f} ms"
               if not np.isfinite(own[name]) else f"{own[name] * 1e3:.1f} ms")
        px, py = peaks[name]
        every = len(suspect) == len(pairs)
        warnings.warn(
            f"trial {name!r} drags the study's delay: its files may be another trial's (its own gyro "
            f"lag behind the markers {lag}, the trials' median {typical * 1e3:.1f} ms; its gyro's peak "
            f"|ω| {number_text(py)} °/s against its markers' {number_text(px)} °/s). "
            + ("Every trial looks so, so they all stay in the delay: the gyro's scale may be off "
               "(characterisation.calibration, imu.gyro_units) rather than the pairing. " if every else
               "It sits out of the delay estimate. ")
            + "Check that its entry in sit_to_stand.files pairs the IMU file and the marker file of one "
            "recording", DataQualityWarning, stacklevel=3)
    return [] if len(suspect) == len(pairs) else list(suspect)
