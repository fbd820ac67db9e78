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
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pandas as pd

__all__ = ["ALIGNMENTS", "METRIC_COLUMNS", "TRIAL_KEYS", "ChainResult", "clock_figures", "peak_norm"]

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


def clock_figures(imu) -> dict:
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

    Subclasses set :attr:`alignment` and :attr:`headline_stage`, hold ``study``,
    ``warnings``, ``comparisons`` and ``imu`` (per trial, with ``saturated``), and implement :meth:`metrics`,
    :meth:`trial_figures` and :meth:`study_figures`.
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
        """RMSE and Pearson r per trial, stage, quantity and axis (:data:`METRIC_COLUMNS`)."""
        raise NotImplementedError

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

    def segment_pose(self, name: str) -> tuple[np.ndarray, float, np.ndarray]:
        """The optical side of trial ``name``: time [s] (N,), rate [Hz], R_G_B (N, 3, 3)."""
        raise NotImplementedError

    def imu_in_si(self, name: str) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """The calibrated IMU of trial ``name``, nothing bridged or filtered: time moved onto
        the optical clock [s] (N,), rate [Hz], ω_S [rad/s] (N, 3) and f_S [m/s²] (N, 3)."""
        raise NotImplementedError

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
