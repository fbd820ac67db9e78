"""Notebook 07's outlook on a study's result: each trial from the IMU alone, against the markers.

VQF (6-D) with gravity from the rests and with a constant gravity, from one filter pass a trial
(:func:`imubio.chains.orientation.outlook_by_gravity`), and the pure-Python Madgwick filter on the
trials a report shows (a few: it takes about a second a trial).
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from imubio.chains import orientation


@dataclass(frozen=True)
class ImuOnlyOutlook:
    """The outlook's trials, by name: ``vqf`` (gravity from the rests), ``vqf_constant_g`` (the
    same filter pass, constant gravity), ``madgwick`` (the ``shown`` trials only) and ``table``
    (``vqf``'s :func:`~imubio.chains.orientation.outlook_table`)."""

    shown: list[str]
    vqf: dict
    vqf_constant_g: dict
    madgwick: dict
    table: pd.DataFrame

    def inclination(self) -> pd.DataFrame:
        """The thigh's inclination error by each filter [°], and VQF's heading drift [°]."""
        return pd.DataFrame({
            "VQF RMSE [°]": self.table["inclination_rmse_deg"],
            "VQF max [°]": self.table["inclination_max_error_deg"],
            "Madgwick RMSE [°]": orientation.outlook_table(self.madgwick)["inclination_rmse_deg"],
            "VQF heading drift [°]": self.table["heading_drift_deg"]})


def imu_only(result, every_trial: bool = False) -> ImuOnlyOutlook:
    """The outlook of ``result`` (a static-pose chain's): VQF on the featured trials, or on every
    trial with ``every_trial``; Madgwick on the featured ones."""
    shown = result.featured_trials()
    trials = result.trial_names if every_trial else shown
    by_gravity = orientation.outlook_by_gravity(result, ("rests", "constant"), trials=trials)
    madgwick = {n: orientation.outlook_trial(result, n, method="madgwick") for n in shown}
    return ImuOnlyOutlook(shown=shown, vqf=by_gravity["rests"], vqf_constant_g=by_gravity["constant"],
                          madgwick=madgwick, table=orientation.outlook_table(by_gravity["rests"]))
