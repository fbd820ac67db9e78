"""The time series a run writes per trial: the calibrated IMU in the segment frame, and what
the metrics compare, sample by sample (``timeseries/`` of a run; docs/results.md).

* ``<trial>_imu.csv`` — the IMU on its own samples, time moved onto the optical clock (the
  measured lag removed), calibrated and rotated into the segment frame B by R_B_S, nothing
  filtered: ``acc_x … acc_z [m/s^2]`` (specific force at the sensor) and ``gyr_x … gyr_z
  [rad/s]`` — gaitmap's column names, each with its unit.
* ``<trial>_compared.csv`` — the two systems as the metrics see them (both low-passed alike):
  ω_B from the IMU and from the optical system [rad/s], the COM's specific force from both
  [m/s²] where the chain has it (static poses), and ``used`` (1: the sample enters the metrics).

Either chain's result serves (:class:`imubio.contract.ChainResult`); numbers are written at
9 significant digits, more than any of them is known to.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["imu_table", "compared_table", "write_timeseries", "write_csv"]

_AXES = "xyz"


def imu_table(result, name: str) -> pd.DataFrame:
    """Trial ``name``'s calibrated IMU in B, on the optical clock (see the module notes)."""
    time, _, omega_S, f_S = result.imu_in_si(name)
    R_B_S = result.R_B_S_of(name)
    acc, gyr = f_S @ R_B_S.T, omega_S @ R_B_S.T
    cols = {"time_s": time}
    cols.update({f"acc_{a} [m/s^2]": acc[:, k] for k, a in enumerate(_AXES)})
    cols.update({f"gyr_{a} [rad/s]": gyr[:, k] for k, a in enumerate(_AXES)})
    return pd.DataFrame(cols)


def compared_table(result, name: str) -> pd.DataFrame:
    """Trial ``name``'s two systems as the metrics compare them (see the module notes)."""
    c = result.comparisons[name]
    cols = {"time_s": c.time}
    # the static chain on the IMU's samples with the COM force; the motion chain on the optical
    # samples at its headline stage (both low-passed): each comparison says which (contract.Comparison)
    series, used = c.compared_series()
    for stem, (values, unit) in series.items():
        cols.update({f"{stem}_{a} [{unit}]": values[:, k] for k, a in enumerate(_AXES)})
    cols["used"] = np.asarray(used, dtype=int)
    return pd.DataFrame(cols)


def write_timeseries(result, folder: str | Path) -> list[Path]:
    """Write both tables of every trial into ``folder`` (created); returns the files written."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name in result.trial_names:
        for kind, table in (("imu", imu_table(result, name)), ("compared", compared_table(result, name))):
            path = folder / f"{name}_{kind}.csv"
            write_csv(table, path)
            written.append(path)
    return written


def write_csv(table: pd.DataFrame, path: str | Path) -> None:
    """``table.to_csv(path, index=False, float_format="%.9g", lineterminator="\\n")``, the same
    bytes, four times as fast: every row formatted by one C-level ``%`` over the whole array
    (pandas formats value by value in Python; on a 200-trial run that was 27 s of 30).

    Integers below 10⁹ print alike under ``%.9g`` and ``%d``; NaN is written empty, as pandas
    writes it. A table outside that (text, larger integers, a name to quote) goes to pandas.
    """
    numeric = all(table[c].dtype.kind in "fiu" for c in table.columns)  # pandas writes a bool as True
    whole = [c for c in table.columns if table[c].dtype.kind in "iu"]
    plain_names = not any(ch in str(c) for c in table.columns for ch in ',"\n\r')
    if not (numeric and plain_names and all(np.abs(table[c].to_numpy()).max(initial=0) < 10**9 for c in whole)):
        table.to_csv(path, index=False, float_format="%.9g", lineterminator="\n")
        return
    values = table.to_numpy(dtype=float)
    row = ",".join(["%.9g"] * values.shape[1]) + "\n"
    body = (row * values.shape[0]) % tuple(values.ravel())
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(",".join(map(str, table.columns)) + "\n")
        f.write(body.replace("nan", ""))  # only a NaN formats with letters n, a, n ("inf" stays)
