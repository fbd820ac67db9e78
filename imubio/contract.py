"""What every chain returns: one result interface for the runner, ``results.json``, the cohort
and the notebooks.

A study runs through one of two chains, by how R_B_S is found (the study's ``alignment``):

* ``"static_poses"`` — the paper's chain (:func:`imubio.chains.pipeline.run`): characterisation,
  five static poses (eq. 1–5), delays, eq. 6 at the COM;
* ``"motion"`` — no static poses (:func:`imubio.chains.motion.run`): lag, R_B_S and the gyro
  offset from each trial's movement.

Both results derive from :class:`ChainResult` and answer the same calls, so a caller never
asks which chain ran (as imucal's calibration files carry their ``cal_type``, a result
carries its :attr:`~ChainResult.alignment`):

* :meth:`~ChainResult.metrics` — one tidy table, one row a trial, stage, quantity and axis;
* :meth:`~ChainResult.trial_figures` — per trial, the figures ``results.json`` keeps, with
  at least :data:`TRIAL_KEYS` (the same keys and units for both chains);
* :meth:`~ChainResult.study_figures` — the study-level figures of ``results.json``;
* :meth:`~ChainResult.featured_trials` — the trials a report shows in full;
* :meth:`~ChainResult.R_B_S_of`, :meth:`~ChainResult.segment_pose` and
  :meth:`~ChainResult.imu_in_si` — per trial, the rotation, the optical segment
  orientation and the calibrated IMU on the optical clock (what an export needs);
* ``study``, ``warnings`` (text, in order) and ``comparisons`` (per trial, by name).

One vocabulary for what both chains keep per trial, by name: ``imu`` (:class:`ImuTrial`), ``segments``
(:class:`SegmentTrial`), ``comparisons`` (a :class:`Comparison`) and ``cutoff_hz`` (the low-pass of
each trial's comparison [Hz]). A field one chain has no value for is None, with its meaning said
in the type's notes; a caller reads the same fields of either chain.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

__all__ = ["ALIGNMENTS", "METRIC_COLUMNS", "TRIAL_KEYS", "ChainResult", "Comparison", "ImuTrial", "SegmentTrial",
           "clock_figures", "peak_norm"]

#: The two chains, by how R_B_S is found.
ALIGNMENTS = ("static_poses", "motion")
#: Columns of :meth:`ChainResult.metrics`, in order.
METRIC_COLUMNS = ("trial", "stage", "quantity", "axis", "unit", "rmse", "r", "n")
#: Keys every trial of :meth:`ChainResult.trial_figures` has, whichever chain ran: the gyro's
#: ω_B against the optical one over the compared samples (the headline stage), all axes
#: pooled (RMSE [°/s], Pearson r, samples), samples at a rail (None where the rails are not
#: known), peak |ω_B| by each system [°/s], the gyro's delay behind the optical system [s]
#: and the trial's duration [s].
TRIAL_KEYS = ("omega_B_rmse_deg_s", "omega_B_r", "samples_compared", "saturated_samples",
              "omega_B_peak_imu_deg_s", "omega_B_peak_markers_deg_s", "delay_gyro_s", "duration_s")


@dataclass(frozen=True)
class ImuTrial:
    """One trial's IMU as either chain keeps it, on the IMU's own samples and clock.

    Attributes
    ----------
    name : str
    time : ndarray, shape (N,) — IMU clock [s]
    fs : float — IMU rate [Hz]
    omega_S : ndarray, shape (N, 3) — calibrated angular velocity of S, in S [rad/s], nothing
        bridged or filtered
    f_S : ndarray, shape (N, 3) — calibrated specific force in S [m/s²], likewise
    calibration : str — what turned the logged values into SI (the characterisation set, a
        calibration file, the datasheet model standing in, or the logger's own units)
    saturated : ndarray of bool, shape (N,), or None — a channel at its rail; None when the
        rails are not known (a logger's SI output without ``imu.accel_rails`` and ``imu.gyro_rails``)
    clock : str — whose clock the IMU was on and, if its own, the offset and how it was found
    clock_offset_s : float or None — IMU clock minus optical clock [s] (None: one clock)
    omega_B, f_sensor_B : ndarray, shape (N, 3), or None — ω [rad/s] and the specific force at
        the sensor [m/s²] rotated into B by the study's one R_B_S, saturated samples bridged, low-passed
        at the markers' cut-off: the static chain's; None in the chain aligned from motion, whose
        R_B_S is each trial's own and whose comparison rotates and filters by stage
    excluded : ndarray of bool, shape (N,), or None — samples kept out of the metrics (saturated,
        with their filter guard band): the static chain's; None where the comparison keeps every
        sample both systems have (the motion chain)
    """

    name: str
    time: np.ndarray
    fs: float
    omega_S: np.ndarray
    f_S: np.ndarray
    calibration: str
    saturated: np.ndarray | None = None
    clock: str = "optical"
    clock_offset_s: float | None = None
    omega_B: np.ndarray | None = None
    f_sensor_B: np.ndarray | None = None
    excluded: np.ndarray | None = None


@dataclass(frozen=True)
class SegmentTrial:
    """One trial's segment B from the optical system, as either chain keeps it, on the optical samples.

    Attributes
    ----------
    name : str
    time : ndarray, shape (N,) — optical clock [s]
    fs : float — optical rate [Hz]
    R_G_B : ndarray, shape (N, 3, 3) — orientation of B in the lab G
    q_G_B : ndarray, shape (N, 4) — the same as quaternions (w, x, y, z), sign-continuous
    omega_B : ndarray, shape (N, 3) — angular velocity of B, in B [rad/s]; NaN in gaps
    cutoff_hz : float or None — low-pass applied to the pose [Hz]; None: as recorded (the
        motion chain filters in its comparison's last stage)
    frame : str — how B was built
    com_G, f_com_B : ndarray, shape (N, 3), or None — the segment's COM in G [m] and its specific
        force in B [m/s²]: the static chain's (the COM placed in the cluster by the static poses);
        None where no pose places it (the motion chain)
    gaps : pandas.Series or None — fraction of missing samples per cluster marker, before filling
        (the static chain's); None where not kept
    fit_rms : ndarray, shape (N,), or None — RMS distance of the markers from a rigid fit of
        their average shape [m] (the motion chain's); None for a rigid body, or where not kept
    """

    name: str
    time: np.ndarray
    fs: float
    R_G_B: np.ndarray
    q_G_B: np.ndarray
    omega_B: np.ndarray
    cutoff_hz: float | None
    frame: str
    com_G: np.ndarray | None = None
    f_com_B: np.ndarray | None = None
    gaps: pd.Series | None = None
    fit_rms: np.ndarray | None = None


class Comparison:
    """What either chain's comparison of one trial answers (``comparison.TrialComparison``,
    ``chains.motion.MotionComparison``): the gyro against the optical ω_B, ``name`` and
    ``time`` (its samples, on the optical clock [s]) among its fields."""

    name: str
    time: np.ndarray

    def metric_rows(self) -> pd.DataFrame:
        """RMSE and Pearson r per stage, quantity and axis, columns :data:`METRIC_COLUMNS`."""
        raise NotImplementedError

    def figures(self) -> dict:
        """The trial's headline figures (:data:`TRIAL_KEYS`, those the comparison knows)."""
        raise NotImplementedError

    def compared_series(self) -> tuple[dict[str, tuple[np.ndarray, str]], np.ndarray]:
        """The series the headline metrics compare, sample by sample on :attr:`time`: by name,
        each (N, 3) with its unit; and ``used`` (bool, (N,): the sample enters the metrics)."""
        raise NotImplementedError


def clock_figures(imu: ImuTrial) -> dict:
    """A trial's IMU (either chain's) on its own clock: the offset found (IMU minus optical [s])
    and how; nothing for one clock."""
    if imu.clock_offset_s is None:
        return {}
    return {"imu_clock_offset_s": imu.clock_offset_s, "imu_clock": imu.clock}


def peak_norm(x: np.ndarray) -> float:
    """Largest |x| over the rows of ``x`` (N, 3), NaN rows ignored; NaN when none is finite."""
    norm = np.linalg.norm(x, axis=1)
    return float(np.nanmax(norm)) if np.isfinite(norm).any() else float("nan")


class ChainResult:
    """The interface both chains' results share (module notes); not made directly.

    Subclasses set :attr:`alignment` and :attr:`headline_stage`; hold ``study``, ``warnings``
    and, per trial by name, ``imu`` (:class:`ImuTrial`), ``segments`` (:class:`SegmentTrial`),
    ``comparisons`` (:class:`Comparison`) and ``cutoff_hz`` (float [Hz]); and implement
    :meth:`trial_figures`, :meth:`study_figures`, :meth:`R_B_S_of` and :meth:`lag_s_of`.
    """

    #: ``"static_poses"`` or ``"motion"`` (:data:`ALIGNMENTS`), stored in ``results.json``.
    alignment: ClassVar[str]
    #: The stage of :meth:`metrics` the headline figures (:data:`TRIAL_KEYS`) are taken at.
    headline_stage: ClassVar[str]

    @property
    def trial_names(self) -> list[str]:
        """The trials, in the study's order."""
        return list(self.comparisons)

    def metrics(self) -> pd.DataFrame:
        """RMSE and Pearson r per trial, stage, quantity and axis (:data:`METRIC_COLUMNS`): every
        comparison's :meth:`Comparison.metric_rows`, one table."""
        return self._memo("metrics", lambda: pd.concat([c.metric_rows() for c in self.comparisons.values()],
                                                       ignore_index=True)).copy()

    def movement_coverage(self) -> dict[str, float] | None:
        """Per trial, the fraction of its movement its metrics cover; None when the chain's
        comparison leaves no sample of the movement out (nothing to cover)."""
        return None

    def trial_figures(self) -> dict[str, dict]:
        """Per trial (by name): the figures ``results.json`` keeps, :data:`TRIAL_KEYS` among them."""
        raise NotImplementedError

    def study_figures(self) -> dict:
        """The study-level figures of ``results.json`` (calibration, alignment, pooled metrics)."""
        raise NotImplementedError

    @property
    def up_G(self) -> np.ndarray:
        """The lab's up in G (unit 3-vector): the study's ``poses.lab_up``, unless the chain
        measured the vertical (the static poses do)."""
        return np.asarray(self.study.lab_up, float)

    def rail_flags(self, name: str) -> np.ndarray | None:
        """Trial ``name``'s IMU samples at a rail (bool, (N,) on the IMU's samples), or None
        when the chain does not know the rails (a logger's SI output without a sensor model)."""
        return self.imu[name].saturated

    def R_B_S_of(self, name: str) -> np.ndarray:
        """R_B_S (3×3) that trial ``name`` is compared with: the study's, or the trial's own."""
        raise NotImplementedError

    def lag_s_of(self, name: str) -> float:
        """The gyro's delay behind the optical system in trial ``name`` [s]: the study's, or the trial's own."""
        raise NotImplementedError

    def segment_pose(self, name: str) -> tuple[np.ndarray, float, np.ndarray]:
        """The optical side of trial ``name``: time [s] (N,), rate [Hz], R_G_B (N, 3, 3)."""
        seg = self.segments[name]
        return seg.time, seg.fs, seg.R_G_B

    def imu_in_si(self, name: str) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """The calibrated IMU of trial ``name``, nothing bridged or filtered: time moved onto
        the optical clock [s] (N,), rate [Hz], ω_S [rad/s] (N, 3) and f_S [m/s²] (N, 3)."""
        imu = self.imu[name]
        return imu.time - self.lag_s_of(name), imu.fs, imu.omega_S, imu.f_S

    def featured_trials(self, max_shown: int = 4) -> list[str]:
        """The trials a report shows in full: all when there are at most ``max_shown``, else
        the one of median ω RMSE, the worst, and the one with most saturated samples.

        Chosen once per result (a report asks several times; each choice computes every
        trial's metrics): the result does not change after the chain.
        """
        return list(self._memo(("featured", max_shown), lambda: self._choose_featured(max_shown)))

    def _memo(self, key, compute):
        """``compute()`` once per result and ``key``: a result does not change after its chain,
        and a report asks for its tables several times (each time over every trial). Kept in the
        instance's ``__dict__`` (a frozen dataclass sets no attribute), so a pickled result (the
        run's shared chain, :mod:`imubio.chains.chain_cache`) carries what was computed."""
        memo = self.__dict__.setdefault("_memo_values", {})
        if key not in memo:
            memo[key] = compute()
        return memo[key]

    def _choose_featured(self, max_shown: int) -> list[str]:
        names = self.trial_names
        if len(names) <= max_shown:
            return names
        table = self.metrics()
        table = table[(table["stage"] == self.headline_stage) & (table["quantity"] == "omega_B")
                      & table["axis"].isin(list("xyz"))]
        rmse = table.groupby("trial", sort=False)["rmse"].mean()
        figures = self.trial_figures()
        ranked = list(rmse.sort_values(kind="stable").index)
        chosen = [ranked[len(ranked) // 2], ranked[-1],
                  max(names, key=lambda n: figures[n]["saturated_samples"] or 0)]
        return list(dict.fromkeys(chosen))
