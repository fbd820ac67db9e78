"""A run's folders: who may write them, and how a finished run is moved into place.

``run`` and ``cohort`` (:mod:`imubio.run.runner`, :mod:`imubio.run.cohort`) write into a private
working folder beside ``--out`` under an OS file lock (:func:`target_lock`,
:func:`work_folder`), and replace ``--out`` only when it is a folder they wrote themselves
and nothing in it changed since: each writes ``imubio_manifest.json`` (every file with its
SHA-256) last, and refuses any folder that holds a file not listed there or changed since,
naming it (:func:`check_target`, :func:`swap_into_place`). The user's own files are only
ever read.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from imubio import suite
from imubio.errors import ImubioError

#: The suite folder (a clone, an ``imubio init`` folder, or the installed copy: :mod:`imubio.suite`).
PROJECT_ROOT = suite.current().root


class Written(list):
    """The files a writer puts into its work folder ``root``, in order; called with each path.

    With ``progress`` each is said on stderr as ``imubio {what}: wrote {path under root}``; the call
    returns the path, so ``say(write_x(...))`` both writes and records.
    """

    def __init__(self, root: Path, what: str, progress: bool):
        super().__init__()
        self.root, self.what, self.progress = Path(root), what, progress

    def __call__(self, path: Path) -> Path:
        self.append(path)
        if self.progress:
            print(f"imubio {self.what}: wrote {Path(path).relative_to(self.root)}", file=sys.stderr)
        return path


class RunError(ImubioError):
    """A notebook run failed, was refused, or was interrupted (one paragraph, no traceback)."""


class RunInterrupted(RunError):
    """The user pressed Ctrl-C; nothing was moved into place."""


# ------------------------------------------------------------------------ locks, folders
@contextlib.contextmanager
def target_lock(target: Path, what: str):
    """Hold an exclusive lock on ``target`` for the run; refuse if another run holds it.

    The lock file lives in the system's temporary folder (named by a hash of the target),
    so neither the repository nor the output folder gets a stray file.
    """
    target = Path(target).resolve()
    folder = Path(tempfile.gettempdir()) / "imubio-locks"
    folder.mkdir(exist_ok=True)
    path = folder / (hashlib.sha1(str(target).encode()).hexdigest()[:16] + ".lock")
    handle = open(path, "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        raise RunError(f"another imubio run ({holder}) is writing {target} right now; wait for it "
                       f"to finish, or {what}") from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"pid {os.getpid()}")
    handle.flush()
    try:
        yield
    finally:
        handle.close()  # releases the lock; the empty file may stay for the next run


def work_folder(target: Path) -> Path:
    """A private folder beside ``target`` (same file system, so the final move is a rename).

    Call with the target's lock held: working folders a killed run left behind are removed.
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    for stale in target.parent.glob(f".{target.name}.partial-*"):
        shutil.rmtree(stale, ignore_errors=True)
    return Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))


#: Files that mark a folder as a complete ``imubio run`` (written last, before the move).
RUN_MARKER = "results.json"
#: What a run or cohort wrote, each file with its SHA-256; written last of all. Only a
#: folder that holds exactly these files, unchanged, is ever replaced by a later run.
RUN_MANIFEST = "imubio_manifest.json"


def file_sha256(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks: the one hash of every manifest."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(folder: Path, kind: str) -> None:
    """List every file below ``folder`` with its SHA-256 in ``folder/imubio_manifest.json``.

    ``kind`` is the command that wrote the folder (``"run"`` or ``"cohort"``).
    """

    top = folder / RUN_MANIFEST
    files = {p.relative_to(folder).as_posix(): file_sha256(p) for p in sorted(folder.rglob("*"))
             if p.is_file() and p != top}
    record = {"written_by": f"python -m imubio {kind}", "kind": kind,
              "rule": (f"imubio {kind} replaces this folder only while it holds exactly the files "
                       "listed here, each with this SHA-256; anything added or changed is kept, "
                       "and the run is refused"),
              "files": files}
    (folder / RUN_MANIFEST).write_text(json.dumps(record, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def _refusal(out: Path, kind: str, what: str) -> RunError:
    return RunError(f"--out {out} {what}; refusing to replace it (imubio {kind} replaces only a "
                    f"folder it wrote itself and that is unchanged since, as listed in its "
                    f"{RUN_MANIFEST}). Nothing was changed: give a new or empty folder, or move "
                    "your files out of it first")


def check_target(out: Path, kind: str = "run", inputs=()) -> None:
    """Refuse an ``--out`` that ``imubio {kind}`` may not replace; return if it may.

    ``inputs``: the files the command reads (``Study.input_files``); none may lie in ``out``,
    which is swapped in whole, even when it is the command's own earlier folder (a study made of
    an earlier export's files would lose them).

    May be written: a folder that does not exist, an empty one, or one holding exactly
    the files its ``imubio_manifest.json`` lists (written by the same command), each
    with the listed SHA-256. Anything else is refused with a :class:`RunError` naming
    the first file that is not the run's own or was changed since; the suite's own
    notebooks/figures/data folders are refused too.
    """

    out = Path(out)
    resolved = out.resolve()
    for root in {PROJECT_ROOT, suite.PACKAGE.parent}:
        if resolved == root or root in resolved.parents and \
                resolved.relative_to(root).parts[0] in ("notebooks", "figures", "data", "imubio"):
            raise RunError(f"--out {out} is inside the suite's own notebooks/figures/data or the installed "
                           "package; give a folder of your own")
    if not out.exists() and not out.is_symlink():
        return
    if out.is_symlink():  # a run is swapped in whole: it would replace the link, not fill its folder
        raise RunError(f"--out {out} is a symbolic link (to {os.readlink(out)}); imubio {kind} writes a new "
                       "folder and swaps it in whole, which would replace the link. Nothing was changed: "
                       f"give the folder it points to ({resolved}) or a new one as --out")
    if not out.is_dir():
        raise _refusal(out, kind, "is a file, not a folder")
    entries = sorted(out.rglob("*"))
    if not entries:
        return
    files = [p for p in entries if p.is_file() or p.is_symlink()]
    try:
        record = json.loads((out / RUN_MANIFEST).read_text(encoding="utf-8"))
        listed = record["files"]
        assert isinstance(listed, dict)
    except (OSError, ValueError, KeyError, TypeError, AssertionError):
        first = (files or entries)[0].relative_to(out).as_posix()
        marker = " (its results.json is not one an imubio run wrote)" if (out / RUN_MARKER).exists() else ""
        raise _refusal(out, kind, f"already holds files that imubio {kind} did not write{marker}: "
                                  f"'{first}' and {len(files) - 1} more") from None
    if record.get("kind", "run") != kind:
        raise _refusal(out, kind, f"was written by imubio {record.get('kind')}, not by imubio {kind}")
    for path in files:
        rel = path.relative_to(out).as_posix()
        if rel == RUN_MANIFEST:
            continue
        if rel not in listed or path.is_symlink():
            raise _refusal(out, kind, f"holds '{rel}', which imubio {kind} did not write")
        if file_sha256(path) != listed[rel]:
            raise _refusal(out, kind, f"holds '{rel}', which was changed after imubio {kind} wrote it")
    # an earlier run's own folder, but a study reads files in it (made from a run's output)
    hit = sorted(str(p) for p in map(Path, inputs) if resolved in p.resolve().parents)
    if hit:
        raise RunError(f"--out {out}: the study's own files are there ({hit[0]}, ...); imubio {kind} "
                       "writes into a folder of its own")


def swap_into_place(work: Path, out: Path, kind: str = "run") -> None:
    """Replace ``out`` by ``work`` (both on one file system); an earlier run is removed after.

    ``out`` is checked again first (a file added while the run computed is never lost).
    """
    write_manifest(work, kind)
    check_target(out, kind)
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        os.replace(out, old)
    os.replace(work, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


