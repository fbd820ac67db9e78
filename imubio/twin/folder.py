"""The twin's folder: written only if it is new, empty, or holds exactly what the twin wrote
there (every file listed in its ``twin_manifest.json`` with the same SHA-256, nothing else).

Everything is written into a temporary sibling folder first and moved into place at the end, so
an interrupted run leaves the target as it was; folders of other data sets beside the twin
(``data/real/``) are carried across untouched.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from imubio.errors import StudyError
from imubio.files.run_folders import file_sha256
from imubio.run.reproducibility import file_differences

#: Written last into every folder the twin writes: each file's SHA-256.
MANIFEST = "twin_manifest.json"


def write_manifest(root: Path, rel_files: list[str]) -> str:
    """Write ``twin_manifest.json`` (each file's SHA-256) last; returns its name."""
    record = {"written_by": "python -m imubio generate (imubio.twin)",
              "rule": ("generate writes into this folder again only while every file in it is "
                       "listed here with this SHA-256 and nothing else is present"),
              "files": {rel: file_sha256(root / rel) for rel in sorted(rel_files)}}
    (root / MANIFEST).write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    return MANIFEST


def _refuse(out: Path, what: str) -> StudyError:
    return StudyError(f"{out} {what}; refusing to overwrite it. imubio generate writes only "
                      "into a new or empty folder, or one it wrote itself and that is unchanged "
                      "since; choose an empty folder with --out")


def check_target(out) -> None:
    """Raise :class:`~imubio.errors.StudyError` unless ``out`` may be (re)written by the twin.

    ``out`` may be written if it does not exist, is an empty folder, or holds exactly
    the files its ``twin_manifest.json`` lists, each with the listed SHA-256 (files the
    manifest lists may be missing), beside folders of other datasets
    (:func:`other_datasets`), which are never read or written. The error names the first
    foreign or edited entry.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = (Path(tmp) / "study.toml").write_text("name = 'our lab'")
    ...     try:
    ...         check_target(tmp)
    ...     except StudyError as err:
    ...         print("refused:", "study.toml" in str(err))
    refused: True
    """
    out = Path(out)
    if not out.exists():
        return
    if not out.is_dir():
        raise _refuse(out, "is a file, not a folder")
    entries = sorted(out.rglob("*"))
    if not entries:
        return
    manifest = out / MANIFEST
    try:
        listed = json.loads(manifest.read_text(encoding="utf-8"))["files"]
        assert isinstance(listed, dict)
    except (OSError, ValueError, KeyError, TypeError, AssertionError):
        first = entries[0].relative_to(out).as_posix()
        raise _refuse(out, f"already holds files that imubio generate did not write (no valid "
                           f"{MANIFEST}; first: '{first}')") from None
    dirs = {Path(rel).parent.as_posix() for rel in listed}
    beside = set(other_datasets(out))
    for path in entries:
        rel = path.relative_to(out).as_posix()
        if rel == MANIFEST or rel.split("/")[0] in beside:
            continue
        if path.is_dir() and not path.is_symlink():
            if not any(d == rel or d.startswith(rel + "/") for d in dirs):
                raise _refuse(out, f"holds a folder '{rel}' that imubio generate did not write")
        elif rel not in listed or path.is_symlink() or not path.is_file():
            raise _refuse(out, f"holds a file '{rel}' that imubio generate did not write")
        elif file_sha256(path) != listed[rel]:
            raise _refuse(out, f"holds '{rel}', which was changed after imubio generate wrote it")


def other_datasets(out) -> list[str]:
    """Top-level folders of ``out`` that a twin manifest there does not list (e.g. ``real/``).

    They hold other data sets kept beside the twin (``data/real/``): ``generate`` leaves
    them as they are and carries them across when it swaps the new twin into place.
    Without a manifest there is nothing to tell them from the user's own files: none.
    """
    out = Path(out)
    try:
        listed = json.loads((out / MANIFEST).read_text(encoding="utf-8"))["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    own = {Path(rel).parts[0] for rel in listed}
    return sorted(p.name for p in out.iterdir()
                  if p.is_dir() and not p.is_symlink() and p.name not in own)


def _keep_agreeing(out: Path, tmp: Path, rel: list[str]) -> None:
    """Keep, byte for byte, each table or JSON file of the twin's earlier output (unchanged since,
    :func:`check_target`) that the new one equals within its quantities' tolerances
    (:mod:`imubio.run.reproducibility`): another CPU's rounding must not rewrite ``data/``."""

    for name in rel:
        before, now = out / name, tmp / name
        if now.suffix in (".csv", ".json") and before.is_file() and \
                all(d.within for d in file_differences(before, now)):
            shutil.copyfile(before, now)


def write_into_place(out: Path, fill) -> list[str]:
    """Run ``fill(tmp) -> [relative paths]`` in a temporary sibling of ``out``, add the
    manifest, then swap the folder into place. On any error ``out`` is left untouched."""
    check_target(out)
    out = Path(os.path.abspath(out))
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.generating-", dir=out.parent))
    except OSError as err:
        raise StudyError(f"cannot create a working folder beside {out} ({err.strerror}); the "
                         "twin writes there first and moves it into place. Choose a folder "
                         "whose parent you can write to") from None
    old, beside = None, []
    try:
        rel = list(fill(tmp))
        if out.exists():
            _keep_agreeing(out, tmp, rel)
        rel.append(write_manifest(tmp, rel))
        if out.exists():
            mode = out.stat().st_mode & 0o7777
            beside = other_datasets(out)
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.replaced-", dir=out.parent))
            old.rmdir()
            os.rename(out, old)
            for name in beside:  # other data sets stay where they were, untouched
                os.rename(old / name, tmp / name)
        else:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o777 & ~umask
        os.chmod(tmp, mode)
        os.rename(tmp, out)
    except BaseException:
        if old is not None and not out.exists():
            for name in beside:
                if (tmp / name).exists():
                    os.rename(tmp / name, old / name)
            os.rename(old, out)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return rel
