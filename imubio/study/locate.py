"""Which study file to read, and its TOML: ``IMUBIO_STUDY`` and the suite's default.

Every notebook reads the study named by the environment variable ``IMUBIO_STUDY``
(default ``data/study.toml`` of the suite folder, :mod:`imubio.suite`: the clone, or a
folder written by ``imubio init``). A relative ``IMUBIO_STUDY`` is looked up from the
working directory first, then from the suite folder, so the same value works from the
shell and from a kernel whose working directory is ``notebooks/``.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from imubio import suite
from imubio.errors import StudyError
from imubio.study.reader import StudyReader

__all__ = ["DEFAULT_STUDY", "PROJECT_ROOT", "read_study_file", "study_path"]

#: The suite folder (:mod:`imubio.suite`) and its twin study, the notebooks' default.
PROJECT_ROOT = suite.current().root
DEFAULT_STUDY = suite.current().default_study


def study_path(path: str | os.PathLike | None = None) -> Path:
    """Resolve the study file to use: ``path``, else ``$IMUBIO_STUDY``, else the default.

    Raises
    ------
    StudyError
        ``IMUBIO_STUDY`` is set but empty, or names a folder rather than a study file.

    Examples
    --------
    >>> study_path().name
    'study.toml'
    """
    given = path if path is not None else os.environ.get("IMUBIO_STUDY")
    if given is None:
        return DEFAULT_STUDY
    if not str(given).strip():
        raise StudyError("IMUBIO_STUDY is set but empty; name your study's TOML file "
                         f"(IMUBIO_STUDY=path/to/study.toml), or unset it to use {DEFAULT_STUDY}")
    candidate = Path(given).expanduser()
    if not (candidate.is_absolute() or candidate.exists()) and (PROJECT_ROOT / candidate).exists():
        candidate = PROJECT_ROOT / candidate
    candidate = candidate.resolve()
    if candidate.is_dir():
        tomls = sorted(p.name for p in candidate.glob("*.toml"))
        has = f"it holds {', '.join(tomls)}" if tomls else "it holds no .toml file"
        raise StudyError(f"the study {str(candidate)!r} is a folder, not a study file ({has}); "
                         "name the study's .toml file itself")
    return candidate


def read_study_file(path: str | os.PathLike | None = None) -> tuple[Path, dict]:
    """The study file's resolved path and its parsed TOML (errors say what to do)."""
    where = study_path(path)
    if not where.exists() and where == DEFAULT_STUDY:
        here = suite.current()
        todo = (f"write it with `imubio generate --out {here.data}`" if here.writable else
                "this is the installed package's copy of the suite, which holds no twin: write a suite "
                "of your own with `imubio init DIR` (notebooks and the twin) and work there")
        raise StudyError(f"no study given and the default, the twin's {str(where)!r}, is missing; {todo}, or "
                         "set IMUBIO_STUDY to your study's TOML file (docs/package.md)")
    if not where.exists() and path is None:  # named by the environment
        default = f", or unset it to use {DEFAULT_STUDY}" if DEFAULT_STUDY.is_file() else ""
        raise StudyError(
            f"study file {str(where)!r} (IMUBIO_STUDY) does not exist; set IMUBIO_STUDY to your study's "
            f"TOML file (README, 'Using your own data'){default}")
    if not where.exists():
        near = sorted(p.name for p in where.parent.glob("*.toml")) if where.parent.is_dir() else []
        holds = (f"; {where.parent} holds {', '.join(near[:8])}" if near else
                 f"; {where.parent} holds no .toml file" if where.parent.is_dir() else
                 f"; its folder {where.parent} does not exist either")
        raise StudyError(f"study file {str(where)!r} does not exist{holds}; check the path")
    try:  # utf-8-sig: editors on some systems start the file with a byte-order mark
        doc = tomllib.loads(where.read_text(encoding="utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise StudyError(f"study file {str(where)!r} is not valid TOML: {err}") from None
    StudyReader(doc, where).refuse_unknown(doc, "")
    return where, doc
