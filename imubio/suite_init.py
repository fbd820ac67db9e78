"""``imubio init DIR``: write the suite (notebooks, the twin generated on the spot, the shipped
recordings) into a folder the user owns, where ``imubio reproduce`` works as in a clone.

It sits above :mod:`imubio.suite` (which only finds suites) and :mod:`imubio.twin` (which
writes the twin), so neither imports the other back.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from imubio import __version__
from imubio.suite import MARKER, SuiteError, shipped, shipped_files
from imubio.twin import TwinConfig, generate
from imubio.twin.writer import KNEE_CONFIG

__all__ = ["init"]


def init(folder: str | os.PathLike, *, config=None, progress: bool = True) -> Path:
    """Write the suite into ``folder``, a folder the user owns; return it.

    ``folder`` gets ``notebooks/`` (the shipped notebooks, with their stored outputs),
    ``data/`` (the digital twin and its knee session ``data/knee/``, generated here by
    :func:`imubio.twin.generate`, beside the
    shipped real recordings and cohort table), an empty ``figures/`` and :data:`MARKER`.
    From inside it, ``imubio reproduce``, ``jupyter lab notebooks/`` and
    ``pytest --nbval notebooks/`` work as in a clone. All-or-nothing: everything is written
    into a working folder beside ``folder`` and renamed into place when complete.

    Parameters
    ----------
    folder : path — new, or an empty folder (nothing is ever overwritten)
    config : imubio.twin.TwinConfig, optional — the twin's knobs (default: the suite's twin,
        the one the shipped notebooks' outputs were computed on)
    progress : bool — one line per step on stderr

    Raises
    ------
    SuiteError
        ``folder`` is a file or holds files, or cannot be written.
    """

    out = Path(folder).absolute()
    if out.exists() and not out.is_dir():
        raise SuiteError(f"{out} is a file; give a new or empty folder for the suite")
    if out.is_dir() and any(out.iterdir()):
        raise SuiteError(f"{out} already holds files ({', '.join(sorted(p.name for p in out.iterdir())[:5])}); "
                         "imubio init never overwrites anything: give a new or empty folder")
    source = shipped()
    files = shipped_files(source)
    if not any(f.startswith("notebooks/") for f in files):
        raise SuiteError(f"no notebooks in {source.notebooks}: this installation of imubio is "
                         "incomplete; reinstall it")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{out.name}.init-", dir=out.parent))
    except OSError as err:
        raise SuiteError(f"cannot write beside {out} ({err.strerror}); choose a folder you can "
                         "write to") from None
    try:
        if progress:
            print(f"imubio init: generating the digital twin into {out / 'data'} ...", file=sys.stderr)
        generate(work / "data", config=config or TwinConfig(), progress=False)
        knee = KNEE_CONFIG if config is None else dataclasses.replace(config, shank=True, figure=False, readme=False)
        generate(work / "data" / "knee", config=knee, progress=False)  # notebook 09's two-sensor session
        for rel in files:  # after the twin, so its manifest marks these as other data sets
            (work / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source.root / rel, work / rel)
        (work / "figures").mkdir()
        (work / MARKER).write_text(json.dumps(
            {"imubio": __version__, "written by": "imubio init",
             "holds": ["notebooks/", "data/", "figures/"]}, indent=1) + "\n", encoding="utf-8")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(work, 0o777 & ~umask)
        if out.exists():
            out.rmdir()  # empty (checked above)
        os.rename(work, out)
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
    if progress:
        print(f"imubio init: wrote {out}: {len(files)} shipped files and the twin; next: "
              f"cd {out} && imubio reproduce (or jupyter lab notebooks/)", file=sys.stderr)
    return out
