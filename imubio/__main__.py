"""Command line: ``imubio reproduce | run | cohort | generate | export | init DIR | inspect FILE | check STUDY |
compare A B``.

``reproduce`` runs the suite's notebooks in place on ``data/`` (``make reproduce``);
``run STUDY.toml --out DIR`` runs them on a study into DIR and leaves the repository
untouched; ``cohort STUDIES... --out DIR`` runs many studies and tabulates them;
``export STUDY.toml --out DIR --to opensim`` writes the trials for OpenSim (TRC, .sto; a session
 of several sensors into one OpenSense folder with its setup files);
``init DIR`` writes the suite (notebooks, the twin's data) into a folder of your own;
``compare A B`` says whether two results.json agree within each quantity's tolerance.
``imubio`` and ``python -m imubio`` are the same command.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from imubio import __version__
from imubio.errors import ImubioError

# Each command imports what it runs inside its own function: `imubio --help`, `inspect` and
# `check` start without the chains', Jupyter's or Dask's imports (about 2 s on this machine).


def _quiet_broken_pipe() -> int:
    """stdout's reader went away (``imubio inspect FILE | head -1``): stop without a traceback.

    Python ignores SIGPIPE, so the write raised BrokenPipeError; stdout is pointed at
    /dev/null so that the interpreter's final flush does not raise again. The exit status
    is the shell's for a process ended by SIGPIPE (128 + 13).
    """
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), sys.stdout.fileno())
    return 141


def _say_warnings(out: Path) -> None:
    """Print the run's warnings (``results.json``'s) on stderr: a mirrored segment frame or a
    dead channel must not wait in a file for the user to open it (printed even with --quiet)."""
    try:
        warned = json.loads((out / "results.json").read_text(encoding="utf-8")).get("warnings") or []
    except (OSError, ValueError):
        return
    for text in warned:
        print(f"imubio run: warning: {text}", file=sys.stderr)
    if warned:
        print(f"imubio run: {len(warned)} warning(s), kept in {out / 'results.json'} ('warnings'); "
              "what each means: docs/errors.md", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    try:
        code = _main(argv)
        sys.stdout.flush()  # a broken pipe shows here when the output fitted the pipe's buffer
        return code
    except BrokenPipeError:
        return _quiet_broken_pipe()


def _positive_int(text: str) -> int:
    """A count of at least 1 for ``--jobs`` / ``--workers`` (0 would run nothing, or hang)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is fewer than 1; give 1 or more, or leave it out "
                                         "for the default (the machine's cores)")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imubio", description=__doc__)
    parser.add_argument("--version", action="version", version=f"imubio {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    rep = sub.add_parser("reproduce", help="run every notebook in place and write figures/")
    rep.add_argument("--notebooks", default=None, help="folder of notebooks (default: the suite's)")
    rep.add_argument("--jobs", type=_positive_int, default=None,
                     help="notebooks run at once (default: cores, at most 4)")

    run = sub.add_parser("run", help="run the study notebooks on a study into DIR (repository untouched)",
                         description="Execute the notebooks the study supports on STUDY.toml into DIR (01-04 and 07 "
                                     "with static poses; the report 08 for a study aligned from motion): the executed "
                                     "notebooks, an HTML copy of each, figures/, results.json and trials.csv. "
                                     "All-or-nothing: a failed run leaves DIR as it was.")
    run.add_argument("study", help="the study TOML file")
    run.add_argument("--out", required=True,
                     help="output folder (new, empty, or an earlier run's that is unchanged since)")
    run.add_argument("--jobs", type=_positive_int, default=None,
                     help="notebooks run at once (default: cores, at most 4)")
    run.add_argument("--no-html", action="store_true", help="skip the HTML copies")
    run.add_argument("--trial-figures", choices=("featured", "all"), default="featured",
                     help="per-trial figures for a few chosen trials (default; fast on many "
                          "trials) or for every trial")
    run.add_argument("--figure-formats", default="png", metavar="LIST",
                     help="what each figure is written as: png (default), or e.g. png,pdf or png,svg for a paper")
    run.add_argument("--record-goals", action="store_true",
                     help="with ground truth: record missed goals in results.json instead of failing "
                          "(the goals are set on the default twin; docs/goals.md)")
    run.add_argument("--quiet", action="store_true", help="no progress output")

    coh = sub.add_parser("cohort", help="run many studies and write a cohort table and notebook 06",
                         description="Run every study (local processes, or a Dask cluster with --scheduler) "
                                     "into DIR/<subject>/, then write DIR/cohort.csv (one row per subject and "
                                     "trial) and the executed 06_cohort notebook on it.")
    coh.add_argument("studies", nargs="+",
                     help="study TOML files, or folders holding study.toml or subject_*/study.toml")
    coh.add_argument("--out", required=True, help="output folder (new, empty, or an earlier cohort's)")
    coh.add_argument("--workers", type=_positive_int, default=None, help="local worker processes (default: cores)")
    coh.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="address of a running Dask scheduler (e.g. tcp://127.0.0.1:8786)")
    coh.add_argument("--results-only", action="store_true",
                     help="per subject only results.json and trials.csv, no notebooks (much faster)")
    coh.add_argument("--keep-going", action="store_true",
                     help="leave a failed subject out of the table (listed in DIR/failed.json)")
    coh.add_argument("--format", choices=("csv", "parquet"), default="csv", help="cohort table format")
    coh.add_argument("--quiet", action="store_true", help="no progress output")

    gen = sub.add_parser("generate", help="regenerate the digital-twin dataset, or a cohort of twins",
                         description="Write the digital twin (default: data/). The folder must be new, "
                                     "empty, or the twin's own unchanged output (twin_manifest.json).")
    gen.add_argument("--out", default=None, help="output folder (default: data; required with --cohort)")
    gen.add_argument("--cohort", type=int, default=None, metavar="N",
                     help="write N twin subjects, DIR/subject_01/... each with its own study.toml")
    gen.add_argument("--seed", type=int, default=None,
                     help="seed of the cohort (default 20050614); only with --cohort")
    gen.add_argument("--knee", action="store_true",
                     help="the knee session (default folder data/knee): the same twin with a second IMU, "
                          "a cluster and malleoli markers on the shank, and study_shank.toml beside "
                          "study.toml (docs/joint_angles.md)")
    gen.add_argument("--quiet", action="store_true", help="no progress output")

    exp = sub.add_parser("export", help="write a study's trials for another tool (OpenSim: TRC and OpenSense .sto)",
                         description="Write per trial the markers as TRC (mm, OpenSim's y-up ground) and the "
                                     "segment orientations as OpenSense orientation files, from the IMU alone "
                                     "and from the markers (docs/opensim.md). DIR must be new, empty or an "
                                     "earlier export; the study's files are never written. A study listing several "
                                     "[[sensors]] goes into one OpenSense folder (every sensor a column, "
                                     "headings agreed, IMUPlacer and IK setup files, the joints as .mot).")
    exp.add_argument("study", help="the study TOML file")
    exp.add_argument("--out", required=True, help="output folder (new, empty, or an earlier export's)")
    exp.add_argument("--to", choices=("opensim", "bids"), default="opensim",
                     help="the target: opensim (default), or bids: a BIDS motion dataset of every trial "
                          "(the calibrated IMU in each segment frame, the markers; docs/results.md)")
    exp.add_argument("--sensor", default=None, metavar="NAME",
                     help="for a study listing several [[sensors]]: export this sensor's segment alone (by "
                          "default the whole session goes into one OpenSense folder)")
    exp.add_argument("--heading", choices=("markers", "base"), default=None,
                     help="a session's headings: each IMU's from its markers (default when the markers give "
                          "every segment), or matched through the joints from the base sensor (no markers)")
    exp.add_argument("--heading-base", default=None, metavar="SENSOR",
                     help="the sensor whose forward direction becomes OpenSim's x (default: the most proximal)")
    exp.add_argument("--quiet", action="store_true", help="no progress output")

    ini = sub.add_parser("init", help="write the suite (notebooks, the twin's data) into a folder of your own",
                         description="Write notebooks/, data/ (the digital twin, generated here, beside the "
                                     "shipped real recordings and cohort table) and figures/ into DIR, a new "
                                     "or empty folder; then `imubio reproduce` in DIR runs the notebooks in place.")
    ini.add_argument("dir", help="the suite's folder (new or empty)")
    ini.add_argument("--quiet", action="store_true", help="no progress output")

    cmp = sub.add_parser("compare", help="whether two results.json agree within each quantity's tolerance",
                         description="Compare two results.json (or the folders `imubio run` wrote): print the "
                                     "largest difference of each quantity and its tolerance (docs/testing.md); "
                                     "exit 0 when every number agrees within it, 1 when not.")
    cmp.add_argument("a", help="results.json, or a run folder holding one")
    cmp.add_argument("b", help="results.json, or a run folder holding one")
    cmp.add_argument("--quiet", action="store_true", help="print only the verdict")

    ins = sub.add_parser("inspect", help="summarise a file before trusting it or describing it in a study",
                         description="C3D: markers, analog channels, gaps, defects. A text table (CSV, TXT): "
                                     "preamble, delimiter, header rows, columns, the time column and its rate, "
                                     "and the [imu.layout] that reads it. HDF5: datasets and attributes. TRC, "
                                     "and a study file, checked as imubio run reads it.")
    ins.add_argument("file", help="a .c3d, .csv/.txt, .h5/.hdf5, .trc or study .toml file")
    ins.add_argument("--json", action="store_true", help="print it as JSON (for scripts)")

    chk = sub.add_parser("check", help="load a study and read every recording, without running notebooks",
                         description="What imubio run would meet first, in seconds: the study's keys, its files, "
                                     "the labels it names, units, the markers' length unit and each IMU clock. "
                                     "Exit 0 when there is no problem, 2 when there is (each named).")
    chk.add_argument("study", help="a study .toml file")
    return parser


def _check(args, parser) -> int:
    from imubio.run.study_check import check_study

    ok, lines = check_study(args.study)
    print("\n".join(lines))
    return 0 if ok else 2


def _inspect(args, parser) -> int:
    from imubio.study.inspect_files import inspect_any, inspect_json

    if args.json:
        print(json.dumps(inspect_json(args.file), indent=2, ensure_ascii=False))
        return 0
    text = inspect_any(args.file)
    print(text, end="" if text.endswith("\n") else "\n")
    return 0


def _compare(args, parser) -> int:
    from imubio.run.reproducibility import compare_results

    same, lines = compare_results(args.a, args.b)
    print("\n".join(lines[-1:] if args.quiet else lines))
    return 0 if same else 1


def _generate(args, parser) -> int:
    if args.cohort is not None and args.knee:
        parser.error("--knee writes one session; it does not go with --cohort")
    if args.cohort is None:
        if args.seed is not None:
            parser.error("--seed goes with --cohort; the default twin's seed is fixed in TwinConfig")
        from imubio.twin import generate
        from imubio.twin.writer import KNEE_CONFIG

        if args.knee:
            generate(Path(args.out or "data/knee"), KNEE_CONFIG, progress=not args.quiet)
        else:
            generate(Path(args.out or "data"), progress=not args.quiet)
    else:
        if args.out is None:
            parser.error("--cohort needs --out DIR (a new or empty folder)")
        if args.cohort < 1:
            parser.error(f"--cohort {args.cohort}: give a number of subjects >= 1")
        from imubio.twin import generate_cohort
        from imubio.twin.cohort import DEFAULT_SEED

        seed = DEFAULT_SEED if args.seed is None else args.seed
        studies = generate_cohort(Path(args.out), args.cohort, seed, progress=not args.quiet)
        if not args.quiet:
            print(f"imubio generate: wrote {len(studies)} subjects to {args.out}", file=sys.stderr)
    return 0


def _init(args, parser) -> int:
    from imubio.suite_init import init

    init(args.dir, progress=not args.quiet)
    return 0


def _reproduce(args, parser) -> int:
    from imubio.run.runner import reproduce

    reproduce(args.notebooks, jobs=args.jobs)
    return 0


def _run(args, parser) -> int:
    from imubio.run.runner import run_study

    out = run_study(args.study, args.out, jobs=args.jobs, progress=not args.quiet,
                    html=not args.no_html, trial_figures=args.trial_figures,
                    figure_formats=tuple(f.strip() for f in args.figure_formats.split(",") if f.strip()),
                    assert_goals=not args.record_goals)
    if not args.quiet:
        print(f"imubio run: wrote {out}", file=sys.stderr)
    _say_warnings(Path(out))
    return 0


def _export(args, parser) -> int:
    from imubio.exports.opensense_session import export_session
    from imubio.exports.opensim_export import export_opensim
    from imubio.study import SENSOR_ENV, load_study
    from imubio.study.session import load_session

    session = load_session(args.study)
    if args.to == "bids":
        from imubio.exports.bids_export import export_bids

        if args.sensor or args.heading or args.heading_base:
            parser.error("--sensor, --heading and --heading-base go with --to opensim; a BIDS export "
                         "holds every sensor")
        written = export_bids(session, args.out, progress=not args.quiet)
        if not args.quiet:
            print(f"imubio export: wrote {len(written)} files to {args.out}", file=sys.stderr)
        return 0
    one = args.sensor is not None or bool(os.environ.get(SENSOR_ENV)) or not session.listed
    if one and (args.heading or args.heading_base):
        parser.error("--heading and --heading-base go with a session's export (no --sensor, "
                     f"no {SENSOR_ENV}); one sensor's export keeps its filter's heading")
    if one:
        written = export_opensim(load_study(args.study, sensor=args.sensor), args.out,
                                 progress=not args.quiet)
    else:
        written = export_session(session, args.out, heading=args.heading, base=args.heading_base,
                                 progress=not args.quiet)
    if not args.quiet:
        print(f"imubio export: wrote {len(written)} files to {args.out}", file=sys.stderr)
    return 0


def _cohort(args, parser) -> int:
    from imubio.run.cohort import run_cohort

    out = run_cohort(args.studies, args.out, workers=args.workers, scheduler=args.scheduler,
                     notebooks=not args.results_only, table_format=args.format,
                     keep_going=args.keep_going,
                     progress=not args.quiet)
    if not args.quiet:
        print(f"imubio cohort: wrote {out}", file=sys.stderr)
    return 0


#: Each subcommand's function: (parsed arguments, the parser for its usage errors) -> exit code.
COMMANDS = {
    "check": _check,
    "inspect": _inspect,
    "compare": _compare,
    "generate": _generate,
    "init": _init,
    "reproduce": _reproduce,
    "run": _run,
    "export": _export,
    "cohort": _cohort,
}


def _main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.command](args, parser)
    except KeyboardInterrupt:
        print("imubio: interrupted; nothing was moved into place", file=sys.stderr)
        return 130
    except ImubioError as err:
        from imubio.run.runner import RunInterrupted

        if isinstance(err, RunInterrupted):
            print("imubio: interrupted (Ctrl-C); the kernels were stopped and nothing was moved into "
                  "place", file=sys.stderr)
            return 130
        print(f"imubio: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
