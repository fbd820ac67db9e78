"""How far the study travels through the library in one run (issue 30, item 3).

The walk is measured, not read off the code: ``imubio run`` (without its notebooks) runs under a
profiler hook that notes, at every call into an ``imubio`` function, whether one of its arguments is
the study (or the session) being run. The walk is the sequence of modules those calls are in, each
module once in a row (its own methods included: the study's home module is one of them). A
*climb* is a step of that walk into a higher layer (``tests/test_contract.py``'s layers) than the
one before: the study handed back up to a caller that passes it down again. Steps that take the
values they use, not the study, keep both counts small.
"""

import sys
import warnings
from pathlib import Path

import pytest

from imubio.run import runner
from imubio.study import Study
from imubio.study.session import Session
from tests.test_contract import LAYERS, _layer

ROOT = Path(__file__).resolve().parents[1]
STUDIES = {"static poses": "data/study.toml", "motion": "data/real/broad/study_07.toml",
           "session": "data/knee/study_knee.toml"}
MAX_MODULES, MAX_CLIMBS = 10, 15


def study_walk(study_path: Path, out: Path) -> list[str]:
    """The modules, in call order, whose functions were handed the study or session."""
    walk: list[str] = []

    def note(frame, event, arg):
        if event != "call" or not frame.f_globals.get("__name__", "").startswith("imubio"):
            return
        code = frame.f_code
        names = code.co_varnames[:code.co_argcount + code.co_kwonlyargcount]
        if any(isinstance(frame.f_locals.get(n), Study | Session) for n in names):
            module = frame.f_globals["__name__"]
            if not walk or walk[-1] != module:
                walk.append(module)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sys.setprofile(note)
        try:
            runner.run_study(study_path, out, progress=False, notebooks=False)
        finally:
            sys.setprofile(None)
    return walk


def climbs(walk: list[str]) -> int:
    return sum(LAYERS.index(_layer(b)) > LAYERS.index(_layer(a)) for a, b in zip(walk, walk[1:], strict=False))


def test_climbs_count_steps_into_a_higher_layer():
    walk = ["imubio.run.runner", "imubio.chains.pipeline", "imubio.study", "imubio.chains.clocks",
            "imubio.study", "imubio.chains.pipeline"]
    assert climbs(walk) == 2  # study -> clocks, study -> pipeline; runner -> pipeline goes down


@pytest.mark.parametrize("kind", list(STUDIES))
def test_the_study_passes_few_modules_in_a_run(tmp_path, kind):
    walk = study_walk(ROOT / STUDIES[kind], tmp_path / "run")
    modules = list(dict.fromkeys(walk))
    assert "imubio.run.runner" in modules and len(walk) > 3, walk  # the hook saw the run
    assert len(modules) <= MAX_MODULES, f"{len(modules)} modules: {modules}"
    assert climbs(walk) <= MAX_CLIMBS, f"{climbs(walk)} climbs: {' > '.join(walk)}"
