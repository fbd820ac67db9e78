"""A two-sensor study against a one-sensor study of the same trials (issue goal: within 2.2×).

On the twin's knee session (``data/knee/``): the thigh's one-sensor study through its chain
(``pipeline.run``) against the session of both units (``study_knee.toml``) computed as
``imubio run`` computes it (each sensor's chain, then the knee compared on every trial,
:func:`imubio.chains.joint_imu.compare_session`), best of three, side by side in one run. Printed:
both times and their ratio, and how much of the session's time the joints take.
Run from anywhere: ``python benchmarks/bench_session.py``.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from imubio.chains import joint_imu, pipeline  # noqa: E402
from imubio.study import load_study  # noqa: E402
from imubio.study.session import load_session  # noqa: E402

KNEE = ROOT / "data" / "knee"


def best_of(fn, n: int = 3) -> float:
    times = []
    for _ in range(n):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    warnings.simplefilter("ignore")
    one = load_study(KNEE / "study.toml")
    session = load_session(KNEE / "study_knee.toml")
    state = {}

    def chains():
        state["chains"] = {n: pipeline.run(s) for n, s in session.studies.items()}

    t_one = best_of(lambda: pipeline.run(one))
    t_chains = best_of(chains)
    t_joints = best_of(lambda: joint_imu.compare_session(session, state["chains"]))
    t_session = t_chains + t_joints
    print(f"one sensor, pipeline.run ({len(one.trials)} trials):      {t_one:6.2f} s")
    print(f"two sensors, both chains:                   {t_chains:6.2f} s")
    print(f"  + the knee on every trial:                {t_joints:6.2f} s")
    print(f"two-sensor study / one-sensor study:        {t_session / t_one:6.2f}x  (goal <= 2.2x)")


if __name__ == "__main__":
    main()
