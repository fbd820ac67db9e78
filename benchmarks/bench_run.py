"""``imubio run`` against ``pipeline.run`` on a 40- and a 200-trial study, and a cohort on 1
against 2 workers.

The 40-trial study is the twin's four sit-to-stand trials, each copied ten times under its own
name (no ground truth, so validation cells skip); the 200-trial one the same trials fifty times.
Printed: the wall times side by side and their ratios, and per trial added from 40 to 200 the
run's time against the chain's (a run's kernel starts are a fixed cost; the rest should grow as
the chain does). Run from anywhere: ``python benchmarks/bench_run.py`` (``--no-cohort``: the
studies only).
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from imubio.run import cohort, discovery, kernels, results, runner  # noqa: E402
from imubio.study import load_study  # noqa: E402
from imubio.twin import generate_cohort  # noqa: E402

STEMS = ("sts_natural_1", "sts_natural_2", "sts_natural_3", "sts_fast_1")


def forty_trials(folder: Path, copies: int = 10) -> Path:
    """The twin's study with each sit-to-stand trial linked ``copies`` times (4 × copies trials)."""
    data = ROOT / "data"
    for p in data.glob("*.c3d"):
        shutil.copy(p, folder / p.name)
    names = []
    for k in range(1, copies + 1):
        for stem in STEMS:
            names.append(f"{stem}_r{k:03d}.c3d")
            shutil.copy(data / f"{stem}.c3d", folder / names[-1])
    text = re.sub(r"ground_truth = .*\n", "", (data / "study.toml").read_text())
    text = re.sub(r"\[sit_to_stand\]\nfiles = \[.*\]",
                  "[sit_to_stand]\nfiles = [" + ", ".join(f'"{n}"' for n in names) + "]", text)
    (folder / "study.toml").write_text(text)
    return folder / "study.toml"


def timed(fn):
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def cpu_seconds() -> float:
    """CPU time [s] of this process and of its finished children (a run's kernels)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def timed_cpu(fn) -> tuple[float, float]:
    """Wall and CPU time [s] of ``fn()``: on a machine other work shares, CPU time is swayed less."""
    cpu = cpu_seconds()
    wall = timed(fn)
    return wall, cpu_seconds() - cpu


def run_and_chain(tmp: Path, trials: int):
    """Wall and CPU times [s] of ``pipeline.run`` and of ``imubio run`` on a study of ``trials`` trials."""
    (tmp / f"s{trials}").mkdir()
    study_file = forty_trials(tmp / f"s{trials}", trials // len(STEMS))
    study = load_study(study_file)
    pipe = timed_cpu(lambda: results.run_pipeline(study))
    run = timed_cpu(lambda: runner.run_study(study_file, tmp / f"run{trials}", progress=False))
    return pipe, run, study


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="imubio-bench-") as tmp:
        tmp = Path(tmp)
        (p40, c40), (r40, rc40), study = run_and_chain(tmp, 40)
        n_notebooks, jobs = len(discovery.study_notebooks(study)), kernels.default_jobs()
        print(f"40 trials: pipeline.run {p40:.1f} s (CPU {c40:.1f} s), imubio run {r40:.1f} s (CPU {rc40:.1f} s, "
              f"kernels included; {n_notebooks} notebooks, {jobs} at once); "
              f"ratio run/pipeline = {r40 / p40:.1f}x (CPU {rc40 / c40:.1f}x)")
        (p200, c200), (r200, rc200), _ = run_and_chain(tmp, 200)
        per = {k: (b - a) / 160 for k, (a, b) in
               {"pipe": (p40, p200), "run": (r40, r200), "pipe_cpu": (c40, c200), "run_cpu": (rc40, rc200)}.items()}
        print(f"200 trials: pipeline.run {p200:.1f} s (CPU {c200:.1f} s), imubio run {r200:.1f} s (CPU {rc200:.1f} s); "
              f"per trial added (40 -> 200): pipeline.run {per['pipe'] * 1e3:.0f} ms "
              f"(CPU {per['pipe_cpu'] * 1e3:.0f}), "
              f"imubio run {per['run'] * 1e3:.0f} ms (CPU {per['run_cpu'] * 1e3:.0f}); "
              f"ratio = {per['run'] / per['pipe']:.2f}x (CPU {per['run_cpu'] / per['pipe_cpu']:.2f}x)")
        print(f"load average (1 min) at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        if "--no-cohort" in sys.argv[1:]:
            return

        # Four twin subjects of the default cohort, each with its own study file and ground
        # truth (a cohort run records the goals in results.json rather than asserting them).
        studies = generate_cohort(tmp / "cohort_in", 4, progress=False)
        t1 = timed(lambda: cohort.run_cohort(studies, tmp / "c1", workers=1, progress=False))
        t2 = timed(lambda: cohort.run_cohort(studies, tmp / "c2", workers=2, progress=False))
        print(f"cohort of 4 (notebooks per subject): 1 worker {t1:.1f} s, 2 workers {t2:.1f} s; "
              f"speed-up = {t1 / t2:.2f}x")


if __name__ == "__main__":
    main()
