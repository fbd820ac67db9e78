"""Executing the suite's notebooks: in place (``reproduce``) or on a study into a folder (``run``).

Both are all-or-nothing. Notebooks execute into a private working folder beside the
target; only when every notebook has run are the results moved into place (one
``os.replace`` per file, or one rename of the whole run folder), so a failed or
interrupted run leaves the target as it was. A second run on the same target is
refused while the first holds its lock (an OS file lock, released when its process
ends, so a killed run never leaves a stale lock). Ctrl-C stops the kernels, discards
the working folder and ends with one line.

``run`` and ``cohort`` replace an existing ``--out`` only when it is a folder they wrote
themselves and nothing in it changed since: each writes ``imubio_manifest.json`` (every
file with its SHA-256) last, and refuses any folder that holds a file not listed there
or changed since, naming it (:func:`check_target`). The user's own files are only ever read.

Which notebooks run is :mod:`imubio.run.discovery`'s; how they execute, :mod:`imubio.run.kernels`'.
"""

from __future__ import annotations

import os
import shutil
import sys
import warnings
from pathlib import Path

from imubio import suite
from imubio.errors import ImubioError, LabelError
from imubio.files.run_folders import (  # noqa: F401 (the run folder's rules; cohort and tests import them here too)
    RUN_MANIFEST,
    RUN_MARKER,
    RunError,
    RunInterrupted,
    check_target,
    swap_into_place,
    target_lock,
    work_folder,
    write_manifest,
)
from imubio.run.discovery import (
    notebook_paths,
    notebooks_of_kind,
    session_notebooks,
    study_notebooks,
)
from imubio.run.kernels import default_jobs, execute_all, notebook_warnings
from imubio.run.timeseries import write_timeseries


# ------------------------------------------------------------------------ the chain, once a run
def _chain_env(work: Path) -> dict:
    """The environment that points a run's notebooks at its shared chain (:func:`_shared_chain`)."""
    from imubio.chains import chain_cache

    return {chain_cache.ENV: str(work / ".chain.pickle")}


def _shared_chain(study, work: Path, progress: bool):
    """Compute the chain on ``study`` into ``work`` (the file :func:`_chain_env` names) for the
    run's notebooks to share, and return the result (the run's own results use it as computed,
    not read back from the file).

    A study the chain refuses gets no file (None): the notebooks then meet the same bad input
    and say where (notebook and cell).
    """
    from imubio.chains import chain_cache

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the notebooks show them
            return chain_cache.compute(study, _chain_env(work)[chain_cache.ENV], progress=progress)
    except ImubioError:
        return None


def _chain_of(study, shared_result):
    """The run's shared chain result when :func:`_shared_chain` made one, else computed here."""
    from imubio.run import results as results_mod

    return shared_result if shared_result is not None else results_mod.run_pipeline(study)


# ------------------------------------------------------------------------ reproduce (in place)
def reproduce(folder: str | os.PathLike | None = None, jobs: int | None = None,
              progress: bool = True) -> None:
    """Execute every notebook of the suite and store its outputs in place; figures to ``figures/``.

    All-or-nothing: notebooks and figures are written to a working folder first and
    moved into place only when every notebook has run. The study is ``$IMUBIO_STUDY``
    (default ``data/study.toml``), as each notebook's parameters cell says. Its
    ``results.json`` (:mod:`imubio.run.results`, computed while the notebooks run) is written
    beside the notebooks, as ``imubio run`` writes it beside its own; README's headline
    table is made from it (:mod:`imubio.report.headline`).

    Raises
    ------
    RunError
        A notebook failed (nothing was changed), another run holds the lock, or Ctrl-C.
    """
    from imubio.report import figures
    from imubio.run import publish
    from imubio.run import results as results_mod
    from imubio.study import load_study

    here = suite.current()
    if folder is None and not here.writable:
        raise RunError(f"reproduce executes the notebooks in place and writes figures/ beside them, "
                       f"and the notebooks found are the installed package's own copy ({here.notebooks}); "
                       "write a suite of your own with `imubio init DIR`, then run `imubio reproduce` in DIR "
                       "(or `imubio run STUDY.toml --out DIR` to run the notebooks on a study into DIR)")
    if folder is None and os.environ.get("IMUBIO_STUDY") is None and not here.default_study.is_file():
        raise RunError(f"the notebooks read the twin's study {here.default_study}, which is missing; "
                       f"write it with `imubio generate --out {here.data}`, or set IMUBIO_STUDY to a study file")
    paths = notebook_paths(folder)
    nb_folder = paths[0].parent
    target_figures = figures.figures_folder()
    study = load_study()  # a bad study stops here, before any kernel starts
    with target_lock(nb_folder, "stop it (Ctrl-C in its terminal) before starting another"):
        work = work_folder(nb_folder)
        try:
            (work / "figures").mkdir()
            shared = {}  # the chain, computed while the kernels start

            env = {"IMUBIO_FIGURES": str(work / "figures"), **_chain_env(work)}
            summary = execute_all(
                paths, lambda p: work / p.name, env=env,
                parameters=None, cwd_for=lambda p: p.parent, jobs=jobs or default_jobs(),
                progress=progress, desc="reproduce",
                prepare=lambda: shared.update(chain=_shared_chain(study, work, progress)),
                extra=lambda: results_mod.study_results(_chain_of(study, shared["chain"])))
            (work / "results.json").write_text(results_mod.dumps(summary), encoding="utf-8")
            # a figure or embedded image that looks the same stays as it was (imubio.run.publish):
            # another CPU's rounding must not rewrite the checkout
            publish.move_figures(work / "figures", target_figures)
            for p in paths:
                publish.keep_stored_images(work / p.name, p)
                os.replace(work / p.name, p)
            os.replace(work / "results.json", nb_folder / "results.json")
        finally:
            shutil.rmtree(work, ignore_errors=True)
    if progress:
        print(f"done: {len(paths)} notebooks executed in place; figures in {target_figures}",
              file=sys.stderr)


# ------------------------------------------------------------------------ run (into a folder)
def run_study(study_path: str | os.PathLike, out: str | os.PathLike, *, jobs: int | None = None,
              progress: bool = True, html: bool = True, notebooks: bool = True,
              folder: str | os.PathLike | None = None, assert_goals: bool = True,
              trial_figures: str = "featured", figure_formats: tuple[str, ...] = ("png",)) -> Path:
    """Run the study notebooks on ``study_path`` into ``out``; the repository is left untouched.

    ``out`` gets the executed notebooks (``NN_*.ipynb``), an HTML copy of each, ``figures/``,
    ``results.json`` (:mod:`imubio.run.results`) and ``trials.csv`` (one row a trial). A
    characterisation-only study (a sensor alone) runs notebook 01 and writes
    ``calibration.json`` and ``calibration_imucal.json`` (:mod:`imubio.files.calibration_files`), and
    no ``trials.csv`` (it has no trials).
    All-or-nothing: everything is written to a working folder beside ``out`` and moved
    into place only when complete; an earlier run in ``out`` is replaced only while it is
    exactly what that run wrote (:func:`check_target`), so a user's file is never deleted.

    Parameters
    ----------
    study_path : path — the study TOML file
    out : path — the run folder (new, empty, or an earlier run's, unchanged since)
    jobs : int, optional — notebooks run at once (default: the machine's cores, ≤ 4)
    progress : bool — a progress bar on stderr: per notebook, and per trial while computing results
    html : bool — write the HTML copies
    notebooks : bool — False: only ``results.json`` and ``trials.csv`` (what a cohort needs)
    trial_figures : {"featured", "all"} — per-trial figures for the few trials the notebooks
        show (fast on many trials), or for every trial
    figure_formats : tuple of str — what each figure is written as: PNG (default; a PDF of
        every figure costs more than its PNG), or with ``"pdf"`` / ``"svg"`` for a paper
    assert_goals : bool — a twin study's validation cells assert the goals (True), or only
        say which were missed (False: a cohort, whose ``results.json`` records them)

    Returns
    -------
    Path — ``out``

    Raises
    ------
    StudyError
        The study cannot be read (before any kernel starts).
    RunError
        A notebook failed (one paragraph naming it and the cell; no ``out`` is written),
        another run is writing ``out``, or Ctrl-C.
    """
    import nbformat

    from imubio.report import figures
    from imubio.run import results as results_mod
    from imubio.study.session import load_session

    try:
        formats = {figures.FORMATS_ENV: ",".join(figures.figure_formats(tuple(figure_formats)))}
    except ValueError as err:
        raise RunError(str(err)) from None
    study_file = Path(study_path).resolve()
    session = load_session(study_file)  # a bad study stops here, before any kernel starts
    out = Path(out).absolute()
    check_target(out, "run", [f for s in session.studies.values() for f in s.input_files()])
    if session.listed:
        return _run_session(session, out, jobs=jobs, progress=progress, html=html, notebooks=notebooks,
                            folder=folder, parameters={"study_path": str(study_file), "assert_goals": assert_goals,
                                                       "trial_figures": trial_figures, "suite_demos": False},
                            formats=formats)
    study = session.studies[session.sensors[0]]
    # The paper's notebooks (01-04, 07) step through its static sets; a study aligned from
    # motion gets its report (08) instead. suite_demos=False: 07's BROAD benchmark does not
    # depend on the study, so only the suite's own run (make reproduce) shows it.
    # A sensor alone gets 01 and its calibration files; a study naming a calibration file has
    # no static set for 01 to show.
    paths = study_notebooks(study, folder) if notebooks else []
    with target_lock(out, "give another --out"):
        work = work_folder(out)
        try:
            if paths:  # the notebooks write the figures; a run without them has none
                (work / "figures").mkdir()

            def compute():
                if study.characterisation_only:  # writes calibration.json, calibration_imucal.json
                    summary = results_mod.characterisation_results(study, work)
                    return summary, results_mod.trials_table(summary)
                result = _chain_of(study, shared["chain"])
                write_timeseries(result, work / "timeseries")  # every trial, sample by sample
                summary = results_mod.study_results(result)
                return summary, results_mod.trials_table(summary)

            # the chain once, shared by the notebooks (each would compute it again), computed
            # while the kernels start
            sharing = paths and not study.characterisation_only
            shared = {"chain": None}

            def prepare():
                if sharing:
                    shared["chain"] = _shared_chain(study, work, progress)

            if paths:
                summary, table = execute_all(
                    paths, lambda p: work / p.name,
                    env={"IMUBIO_FIGURES": str(work / "figures"), **formats, **(_chain_env(work) if sharing else {})},
                    prepare=prepare,
                    parameters={"study_path": str(study_file), "assert_goals": assert_goals,
                                "trial_figures": trial_figures, "suite_demos": False},
                    cwd_for=lambda p: p.parent,
                    jobs=jobs or default_jobs(), progress=progress, html=html,
                    desc=f"run {study.name[:30]}", extra=compute)
            else:
                try:
                    summary, table = compute()
                except KeyboardInterrupt:
                    raise RunInterrupted("interrupted (Ctrl-C)") from None
            if paths:
                summary["notebook_warnings"] = {
                    p.name: [results_mod.relative_text(w, study_file.parent) for w in
                             notebook_warnings(nbformat.read(work / p.name, as_version=4))]
                    for p in paths}
            if not study.characterisation_only:  # a sensor alone has no trials: no empty table
                table.to_csv(work / "trials.csv", index=False, float_format="%.9g", lineterminator="\n")
            (work / RUN_MARKER).write_text(results_mod.dumps(summary), encoding="utf-8")
            (work / ".chain.pickle").unlink(missing_ok=True)  # the run's own; not a result
            swap_into_place(work, out)
        finally:
            if work.exists():
                shutil.rmtree(work, ignore_errors=True)
    return out


def run_cohort_notebook(table_path: Path, out: Path, *, progress: bool = True, html: bool = True,
                        folder: str | os.PathLike | None = None) -> list[Path]:
    """Execute the cohort notebooks (``runs_on: cohort``) on ``table_path`` into ``out``.

    ``out`` is a working folder the caller moves into place; figures go to ``out/figures``.
    """
    paths = notebooks_of_kind("cohort", folder)
    (out / "figures").mkdir(exist_ok=True)
    execute_all(paths, lambda p: out / p.name, env={"IMUBIO_FIGURES": str(out / "figures")},
                parameters={"table_path": str(Path(table_path).resolve())},
                cwd_for=lambda p: p.parent, jobs=1, progress=progress, html=html, desc="cohort notebook")
    return [out / p.name for p in paths]


def _run_session(session, out: Path, *, jobs, progress, html, notebooks, folder, parameters, formats) -> Path:
    """:func:`run_study` on a study of several sensors: each sensor's chain and notebooks into
    ``out/<sensor>/`` (laid out as a one-sensor run: its notebooks, figures, ``results.json``
    and ``trials.csv``), the session notebooks (the joints, 09), each joint's angles frame by
    frame (``joints/<joint>_<trial>.csv``, :func:`imubio.chains.joint_imu.angles_table`) and the
    session's ``results.json`` (:func:`imubio.run.results.session_results`) and ``trials.csv`` (a
    row a sensor and trial) in ``out``. When the joints cannot be compared (no still start to
    match the headings over, say), the sensors' reports are written all the same and
    ``results.json``'s warnings say why the joints are missing."""
    import nbformat

    from imubio.chains import chain_cache, joint_imu
    from imubio.run import results as results_mod
    from imubio.study import SENSOR_ENV

    def warnings_of(paths, where):
        return {p.name: [results_mod.relative_text(w, Path(session.path).parent) for w in
                         notebook_warnings(nbformat.read(where / p.name, as_version=4))] for p in paths}

    groups = {name: study_notebooks(study, folder) if notebooks else [] for name, study in session.studies.items()}
    joint_paths = session_notebooks(session, folder) if notebooks else []
    run = dict(parameters=parameters, cwd_for=lambda p: p.parent, jobs=jobs or default_jobs(),
               progress=progress, html=html)
    with target_lock(out, "give another --out"):
        work = work_folder(out)
        try:
            chains, caches = {}, {}
            for name, study in session.studies.items():  # each sensor's chain once, for its notebooks too
                (work / name).mkdir()
                caches[name] = work / name / ".chain.pickle"
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")  # kept in the result; the notebooks show them
                        chains[name] = chain_cache.compute(study, caches[name], progress=progress)
                except LabelError as err:       # a trial's file without this sensor's labels
                    raise RunError(f"sensor {name!r}: {err}. A session's trials are recorded with every "
                                   f"sensor: correct sensor {name!r}'s labels, or leave the trial whose file "
                                   "lacks them out of sit_to_stand.files") from None
                except ImubioError as err:
                    raise RunError(f"sensor {name!r}: {err}") from None
            compared, joint_notes = {}, []
            if session.joints:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    try:
                        compared = joint_imu.compare_session(session, chains)
                    except ImubioError as err:      # each sensor's reports are still written
                        joint_paths = []            # notebook 09 would only fail the same way
                        joint_notes.append(f"joints: not compared: {err}")
                joint_notes[:0] = [f"joints: {w.message}" for w in caught]
            summary = results_mod.session_results(session, chains, compared)
            summary["warnings"] += list(dict.fromkeys(joint_notes))
            joint_imu.write_angles(compared, work / "joints")
            for name, paths in groups.items():
                if paths:
                    (work / name / "figures").mkdir()
                    execute_all(paths, lambda p, n=name: work / n / p.name, desc=f"run {name}",
                                env={"IMUBIO_FIGURES": str(work / name / "figures"), SENSOR_ENV: name, **formats,
                                     chain_cache.ENV: str(caches[name])}, **run)
                    summary["sensors"][name]["notebook_warnings"] = warnings_of(paths, work / name)
            if joint_paths:
                (work / "figures").mkdir()
                execute_all(joint_paths, lambda p: work / p.name, desc="run joints",
                            env={"IMUBIO_FIGURES": str(work / "figures"), **formats,
                                 chain_cache.ENV: os.pathsep.join(str(c) for c in caches.values())}, **run)
                summary["notebook_warnings"] = warnings_of(joint_paths, work)
            for name, doc in summary["sensors"].items():
                results_mod.trials_table(doc).to_csv(work / name / "trials.csv", index=False, float_format="%.9g",
                                                     lineterminator="\n")
                (work / name / RUN_MARKER).write_text(results_mod.dumps(doc), encoding="utf-8")
                caches[name].unlink(missing_ok=True)  # the run's own; not a result
            results_mod.trials_table(summary).to_csv(work / "trials.csv", index=False, float_format="%.9g",
                                                     lineterminator="\n")
            (work / RUN_MARKER).write_text(results_mod.dumps(summary), encoding="utf-8")
            swap_into_place(work, out)
        except KeyboardInterrupt:
            raise RunInterrupted("interrupted (Ctrl-C)") from None
        finally:
            if work.exists():
                shutil.rmtree(work, ignore_errors=True)
    return out
