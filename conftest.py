"""pytest hooks for the whole checkout (the notebooks' nbval items included).

The tests leave the checkout as it was: figures go to a temporary ``IMUBIO_FIGURES`` folder
(nbval's kernels inherit it), and the session fails if any file of ``data/``, ``figures/`` or
``notebooks/`` changed while it ran.

When ``make test`` finds a notebook's stored outputs differ and they were made on a study
other than the default (after ``IMUBIO_STUDY=... make reproduce``), it says so in one line,
with how to get back, instead of leaving only nbval's cell-by-cell diff.
"""

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent
#: What a test may read but never write.
GUARDED = ("data", "figures", "notebooks")


def _snapshot() -> dict[str, str]:
    return {p.relative_to(ROOT).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for folder in GUARDED for p in sorted((ROOT / folder).rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts and ".ipynb_checkpoints" not in p.parts}


def pytest_configure(config):
    if "IMUBIO_FIGURES" not in os.environ:     # the notebooks' figures, away from figures/
        folder = tempfile.mkdtemp(prefix="imubio-test-figures-")
        os.environ["IMUBIO_FIGURES"] = folder
        config._imubio_figures = folder
    config._imubio_snapshot = _snapshot()


def pytest_sessionfinish(session, exitstatus):
    config = session.config
    if getattr(config, "_imubio_figures", None):
        shutil.rmtree(config._imubio_figures, ignore_errors=True)
    before = getattr(config, "_imubio_snapshot", None)
    if before is None or hasattr(config, "workerinput"):
        return
    after = _snapshot()
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    if changed:
        config._imubio_changed = changed
        session.exitstatus = 1

# ------------------------------------------------------------------ nbval after a run elsewhere
_DEFAULT_STUDY_LINE = None


def _stored_study(path: Path) -> str | None:
    """The study a notebook's stored outputs were made on (its setup cell prints ``study: <name>``)."""
    import json
    import re

    try:
        nb = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    for cell in nb.get("cells", []):
        for out in cell.get("outputs", []):
            text = "".join(out.get("text", "")) if out.get("output_type") == "stream" else ""
            if (m := re.search(r"^study: (.+)$", text, re.M)):
                return m.group(1).strip()
    return None


def pytest_runtest_makereport(item, call):
    """When nbval finds a notebook's outputs differ and they were made on another study, say so in one line."""
    if call.when != "call" or call.excinfo is None or not str(item.fspath).endswith(".ipynb"):
        return
    global _DEFAULT_STUDY_LINE
    if _DEFAULT_STUDY_LINE is None:
        import tomllib
        try:
            default = Path(__file__).resolve().parent / "data" / "study.toml"
            _DEFAULT_STUDY_LINE = tomllib.loads(default.read_text(encoding="utf-8"))["name"]
        except (OSError, ValueError, KeyError):
            return
    stored = _stored_study(Path(str(item.fspath)))
    if stored is not None and stored != _DEFAULT_STUDY_LINE:
        item.add_report_section("call", "imubio", (
            f"notebooks/{Path(str(item.fspath)).name} holds outputs of study {stored!r}, not the default "
            f"{_DEFAULT_STUDY_LINE!r}: run `git checkout notebooks figures` or `make reproduce`"))
        item.config._imubio_other_study = (Path(str(item.fspath)).name, stored)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    changed = getattr(config, "_imubio_changed", None)
    if changed:
        terminalreporter.write_line(
            f"imubio: the tests changed {len(changed)} file(s) of the checkout, which they must only read: "
            + ", ".join(changed[:8]) + (" ..." if len(changed) > 8 else ""), red=True)
    hit = getattr(config, "_imubio_other_study", None)
    if hit:
        terminalreporter.write_line(
            f"imubio: notebooks hold outputs of study {hit[1]!r} (e.g. {hit[0]}), not the default: "
            "run `git checkout notebooks figures` or `make reproduce`", red=True)
