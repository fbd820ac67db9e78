"""Many studies at once: run each (Dask), tabulate them, and run the cohort notebook on the table.

``python -m imubio cohort STUDIES... --out DIR`` runs every study with
:func:`imubio.run.runner.run_study` into ``DIR/<subject>/`` — on local worker processes
(``dask.distributed.LocalCluster``) by default, or on a running Dask cluster given its
scheduler address — then writes ``DIR/cohort.csv`` (one row per subject and trial;
:func:`imubio.run.results.trials_table` stacked, with a ``subject`` column) and the
executed ``06_cohort`` notebook on it. Like ``run`` it is all-or-nothing: everything
goes to a working folder beside ``DIR`` and is moved into place when complete.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from imubio import metrics, suite
from imubio.errors import ImubioError
from imubio.run import runner
from imubio.run.results import trials_table
from imubio.run.runner import (
    RUN_MARKER,
    RunError,
    RunInterrupted,
    check_target,
    default_jobs,
    run_cohort_notebook,
    swap_into_place,
    target_lock,
    work_folder,
)

PROJECT_ROOT = suite.current().root
#: The committed default cohort table (``generate --cohort 4``, then ``cohort --results-only``).
DEFAULT_TABLE = suite.current().data / "cohort" / "cohort.csv"
TABLE_NAME = "cohort"


def expand_studies(items) -> list[tuple[str, Path]]:
    """``(subject, study.toml)`` pairs from study files or folders, in the order given.

    A folder stands for its ``study.toml``, or, when it has none, for every
    ``*/study.toml`` below it (a cohort written by ``generate --cohort``). The subject is
    the study file's folder name (made unique with a number when two coincide).

    Raises
    ------
    ImubioError
        Something given is neither a study file nor a folder with study files.
    """
    found = []
    for item in items:
        path = Path(item)
        if path.is_file():
            found.append(path)
        elif (path / "study.toml").is_file():
            found.append(path / "study.toml")
        elif path.is_dir() and (subs := sorted(path.glob("*/study.toml"))):
            found.extend(subs)
        else:
            raise ImubioError(f"{item!r} is neither a study file nor a folder holding study.toml or "
                              "*/study.toml; give study TOML files or a cohort folder (generate --cohort)")
    first = {}
    for study in found:  # one study listed twice would run twice and count twice
        if study.resolve() in first:
            raise ImubioError(f"{study} is given twice (also as {first[study.resolve()]}); a cohort "
                              "lists each study once")
        first[study.resolve()] = study
    names, out = set(), []
    for i, study in enumerate(found, 1):
        name = study.resolve().parent.name or f"study_{i:02d}"
        if name in names:
            name = f"{name}_{i:02d}"
        names.add(name)
        out.append((name, study.resolve()))
    return out


def _run_one(subject: str, study: str, out: str, notebooks: bool) -> dict:
    """One subject on a worker: run the study into ``out``; return its results.json content."""

    try:
        # a subject that misses a goal by a hair is a result, not a failed run
        runner.run_study(study, out, jobs=1, progress=False, notebooks=notebooks, assert_goals=False)
    except ImubioError as err:  # returned, not raised: the worker would log a traceback
        return {"error": str(err)}
    except Exception as err:  # noqa: BLE001 - not an input error imubio knows: said, not a traceback
        return {"error": f"{type(err).__name__}: {err} (an error imubio does not expect on any "
                         "input: please report it with the study)"}
    return json.loads((Path(out) / RUN_MARKER).read_text(encoding="utf-8"))


def without_trials(docs: dict[str, dict], studies: dict, out: Path) -> str | None:
    """What to say of subjects whose run has no trials (a study of the sensor alone), or None.

    Such a subject has no row in the cohort table; its run (notebook 01, its calibration
    files) is still kept in ``out/<subject>``.

    Raises
    ------
    RunError
        Every subject is without trials: a cohort compares trials across subjects.

    Examples
    --------
    >>> docs = {"s1": {"trials": {"t": {}}}, "unit": {"trials": {}, "calibration_files": ["calibration.json"]}}
    >>> print(without_trials(docs, {"s1": "a.toml", "unit": "u.toml"}, Path("co"))[:65])
    subject unit (u.toml) has no trials (a study of the sensor alone:
    """
    empty = [name for name, doc in docs.items() if "sensors" not in doc and not doc.get("trials")]
    if not empty:
        return None
    said = []
    for name in empty:
        files = docs[name].get("calibration_files") or []
        what = f"a study of the sensor alone: it wrote {', '.join(files)}" if files else "no sit-to-stand trials"
        said.append(f"subject {name} ({studies.get(name, '?')}) has no trials ({what})")
    if len(empty) == len(docs):
        raise RunError("; ".join(said) + ": a cohort compares trials across subjects, and none has any; "
                       "give studies with trials (a unit alone runs with imubio run)")
    where = (f"it has no row in the cohort table; its run is in {out / empty[0]}" if len(empty) == 1 else
             f"they have no rows in the cohort table; their runs are in {out}")
    return "; ".join(said) + ", so " + where


def cohort_table(docs: dict[str, dict]) -> pd.DataFrame:
    """One row per subject and trial from ``{subject: results.json dict}`` (in that order).

    Examples
    --------
    >>> doc = {"study": "s", "trials": {"t1": {"omega_B_rmse_deg_s": 0.5}}, "delay_gyro_s": 0.004,
    ...        "delay_accel_s": 0.003, "marker_cutoff_hz": 4.0, "R_B_S_predicted_error_deg": 0.1}
    >>> cohort_table({"subject_01": doc})[["subject", "trial", "omega_B_rmse_deg_s"]].values.tolist()
    [['subject_01', 't1', 0.5]]
    """

    frames = [trials_table(doc).assign(subject=subject) for subject, doc in docs.items()]
    table = pd.concat(frames, ignore_index=True)
    return table[["subject"] + [c for c in table.columns if c != "subject"]]


def read_table(path: str | os.PathLike | None = None) -> pd.DataFrame:
    """The cohort table (CSV or Parquet); default: the suite's committed one (``data/cohort/``)."""
    path = Path(path) if path is not None else DEFAULT_TABLE
    if not path.is_file():
        raise ImubioError(f"cohort table {str(path)!r} does not exist; write one with "
                          "`python -m imubio cohort STUDIES... --out DIR`")
    return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)


def write_table(table: pd.DataFrame, path: Path) -> Path:
    """Write the cohort table as CSV (fixed float format, so reruns match) or Parquet."""
    if path.suffix == ".parquet":
        table.to_parquet(path, index=False)
    else:
        table.to_csv(path, index=False, float_format="%.9g", lineterminator="\n")
    return path


# ------------------------------------------------------------------------ what notebook 06 shows
def unsaturated(table: pd.DataFrame) -> pd.DataFrame:
    """The trials in which the gyro never saturated (its peak was measured, not clipped)."""
    # None (no rails known: a logger's SI output) counts as unclipped; notebook 06 says how many
    return table[table["saturated_samples"].fillna(0) == 0]


def bland_altman_peaks(table: pd.DataFrame) -> pd.Series:
    """Bland–Altman of peak |ω_B| by the gyro against the markers [°/s], over unsaturated trials.

    A trial whose gyro saturated is left out: its peak lies in the clipped stretch, which
    the comparison excludes. Returns bias, lower and upper 95 % limits (bias ± 1.96 sd),
    and the number of trials.
    """
    table = unsaturated(table)
    imu = table["omega_B_peak_imu_deg_s"].to_numpy(float)
    mark = table["omega_B_peak_markers_deg_s"].to_numpy(float)
    bias, lo, hi = metrics.bland_altman(imu, mark)
    return pd.Series({"bias [°/s]": float(bias), "lower 95 % [°/s]": float(lo),
                      "upper 95 % [°/s]": float(hi), "trials": int(np.isfinite(imu - mark).sum())})


def subject_labels(table: pd.DataFrame) -> pd.Series:
    """Whose each row is: the subject, or for a session of several sensors (a ``sensor``
    column) ``"subject · sensor"``, so two units on one subject are never summarised as one.

    Examples
    --------
    >>> t = pd.DataFrame({"subject": ["s1", "s1", "s2"], "sensor": ["thigh", "shank", None]})
    >>> subject_labels(t).tolist()
    ['s1 · thigh', 's1 · shank', 's2']
    """
    if "sensor" not in table:
        return table["subject"].astype(str)
    sensor = table["sensor"]
    return table["subject"].astype(str).where(sensor.isna(), table["subject"].astype(str) + " · " + sensor.astype(str))


def per_subject(table: pd.DataFrame) -> pd.DataFrame:
    """One row per subject (per sensor of a session: :func:`subject_labels`): its calibration
    figures and its worst trial's agreement."""
    agg = {"omega_B_rmse_deg_s": "max", "omega_B_r": "min", "f_com_B_rmse_m_s2": "max",
           "f_com_B_r": "min", "saturated_samples": "sum", "delay_gyro_s": "first",
           "delay_accel_s": "first", "R_B_S_error_deg": "first", "delay_gyro_error_ms": "first"}
    # a study aligned from motion has no COM force, accelerometer delay or truth: left out
    return table.groupby(subject_labels(table).rename("subject"), sort=False).agg(
        {k: v for k, v in agg.items() if k in table})


def outliers(table: pd.DataFrame, k: float = 3.0) -> pd.DataFrame:
    """Trials whose ω or force RMSE lies more than ``k`` scaled MADs above the cohort's median.

    The scaled MAD (1.4826 · median |x − median|) is the robust standard deviation, so one
    bad subject does not hide itself by inflating the spread. Columns: subject, trial, the
    figure, its value, the cohort median and the threshold.
    """
    rows, who = [], subject_labels(table)
    for col in ("omega_B_rmse_deg_s", "f_com_B_rmse_m_s2"):
        if col not in table or not table[col].notna().any():
            continue  # no COM force in a cohort aligned from motion
        x = table[col].to_numpy(float)
        med = float(np.nanmedian(x))
        mad = 1.4826 * float(np.nanmedian(np.abs(x - med)))
        limit = med + k * mad
        for i in np.flatnonzero(x > limit):
            rows.append({"subject": who.iloc[i], "trial": table["trial"].iloc[i],
                         "figure": col, "value": float(x[i]), "median": med, "threshold": limit})
    return pd.DataFrame(rows, columns=["subject", "trial", "figure", "value", "median", "threshold"])


# ------------------------------------------------------------------------ running a cohort
def _client(workers: int | None, scheduler: str | None):
    from dask.distributed import Client, LocalCluster  # Dask only for a cohort (1–2 s to import)

    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(n_workers=workers or default_jobs(), threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None, silence_logs=50)
    return Client(cluster), cluster


def run_cohort(studies, out, *, workers: int | None = None, scheduler: str | None = None,
               notebooks: bool = True, table_format: str = "csv", progress: bool = True,
               html: bool = True, keep_going: bool = False) -> Path:
    """Run every study and write the cohort folder ``out`` (module notes); return ``out``.

    Parameters
    ----------
    studies : sequence of path — study files or folders (:func:`expand_studies`)
    out : path — new, empty, or an earlier cohort's folder, unchanged since
    workers : int, optional — local worker processes (default: the machine's cores, ≤ 4)
    scheduler : str, optional — address of a running Dask scheduler; then ``workers`` is unused
    notebooks : bool — False: per subject only results.json and trials.csv (``--results-only``);
        the cohort notebook runs either way
    table_format : {"csv", "parquet"}
    keep_going : bool — a failed subject is left out of the table (and listed in
        ``failed.json``) instead of failing the cohort

    Raises
    ------
    RunError
        A subject's run failed (the message names the subject, notebook and cell; no
        ``out`` is written), another run is writing ``out``, or Ctrl-C.
    """
    from tqdm.auto import tqdm  # tqdm only with progress on

    subjects = expand_studies(studies)
    out = Path(out).absolute()
    check_target(out, "cohort", [path for _, path in subjects])  # the studies' folders stay the user's
    with target_lock(out, "give another --out"):
        work = work_folder(out)
        client = cluster = None
        try:
            client, cluster = _client(workers, scheduler)
            from dask.distributed import as_completed  # Dask only for a cohort

            futures = {client.submit(_run_one, name, str(study), str(work / name), notebooks,
                                     key=f"imubio-{name}-{os.getpid()}", pure=False): name
                       for name, study in subjects}
            docs, failed = {}, {}
            bar = tqdm(total=len(futures), desc="cohort", unit="subject", disable=not progress,
                       file=sys.stderr)
            try:
                for future in as_completed(futures):
                    name = futures[future]
                    try:
                        doc = future.result()
                    except Exception as err:  # noqa: BLE001 - e.g. the worker process died
                        doc = {"error": f"its worker failed ({type(err).__name__}: {err})"}
                    if "error" in doc:
                        message = f"subject {name} ({dict(subjects)[name]}): {doc['error']}"
                        if not keep_going:
                            raise RunError(message)
                        failed[name] = doc["error"]
                        bar.write(f"  failed, left out: {message}", file=sys.stderr)
                    else:
                        docs[name] = doc
                    bar.update(1)
            finally:
                bar.close()
            if not docs:
                raise RunError("every subject failed: " + "; ".join(f"{k}: {v}" for k, v in failed.items()))
            note = without_trials(docs, dict(subjects), out)
            if note:  # said whether or not progress is shown: a subject missing from the table is news
                print(f"imubio cohort: {note}", file=sys.stderr)
            kinds = {name: doc.get("alignment", "static_poses") for name, doc in docs.items()}
            table = cohort_table({name: docs[name] for name, _ in subjects if name in docs})
            if failed:

                (work / "failed.json").write_text(json.dumps(failed, indent=2, ensure_ascii=False) + "\n",
                                                  encoding="utf-8")
            table_path = write_table(table, work / f"{TABLE_NAME}.{table_format}")
            if set(kinds.values()) == {"motion"}:
                # notebook 06 shows the static-pose chain's calibration across subjects (delays,
                # R_B_S against the truth), which studies aligned from motion do not have; a
                # mixed cohort's table holds one row a trial either way (imubio.contract)
                if progress:
                    print(f"imubio cohort: every subject is aligned from motion; notebook 06 shows the "
                          f"static-pose chain's calibration, so only {table_path.name} is written", file=sys.stderr)
            else:
                run_cohort_notebook(table_path, work, progress=progress, html=html)
            swap_into_place(work, out, "cohort")
        except KeyboardInterrupt:
            raise RunInterrupted("interrupted (Ctrl-C)") from None
        finally:
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
            if work.exists():
                shutil.rmtree(work, ignore_errors=True)
    return out
