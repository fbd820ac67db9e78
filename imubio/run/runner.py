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

Which notebooks take a study is said by each notebook's metadata
``{"imubio": {"runs_on": "study" | "session" | "cohort" | "fixed"}}``: ``study`` notebooks run
on one sensor's study (01–04, 07, 08), ``session`` on a study of several sensors with its
joints (09), ``cohort`` on a cohort table (06), ``fixed`` on their own data (05).
A notebook without the marker is classed by its ``parameters`` cell (``study_path`` →
study, ``table_path`` → cohort, else fixed).

Execution uses nbclient with the parameters injected the papermill way (a cell tagged
``injected-parameters`` after the one tagged ``parameters``); kernels talk over IPC
sockets in a private folder, so nothing listens on the network, and run in their own
session, so a Ctrl-C in the terminal reaches only this process.
"""

from __future__ import annotations

import contextlib
import copy
import os
import queue
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
import warnings
from concurrent.futures import ALL_COMPLETED, FIRST_EXCEPTION, Future, wait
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
from imubio.run.timeseries import write_timeseries

#: The suite folder (a clone, an ``imubio init`` folder, or the installed copy: :mod:`imubio.suite`).
PROJECT_ROOT = suite.current().root
NOTEBOOKS = suite.current().notebooks
KERNEL = "python3"
KINDS = ("study", "session", "cohort", "fixed")
#: Notebook metadata that the committed notebooks keep (nothing machine-specific).
_KERNELSPEC = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": KERNEL}
_LANGUAGE = {"name": "python", "pygments_lexer": "ipython3", "file_extension": ".py",
             "mimetype": "text/x-python"}
_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
#: The id of the cell holding the injected parameters (the same on every run).
INJECTED_ID = "injected-parameters"


def _defer_iri_grammar() -> None:
    """Let ``rfc3987_syntax`` load when it is first used, not when nbformat is imported.

    nbformat imports jsonschema, which imports ``rfc3987_syntax`` for its optional IRI format
    check, and that compiles its lark grammars on import: 1.2-1.7 s of a run's start, for a
    check nbformat's schema never makes. A stand-in module takes its place until then; its
    one function (the only name jsonschema takes from it) imports the real module on first
    call and hands over to it, so an IRI check, if any, is the same.
    """
    import importlib.util
    import types

    name = "rfc3987_syntax"
    if name in sys.modules or "jsonschema" in sys.modules or importlib.util.find_spec(name) is None:
        return
    stand_in = types.ModuleType(name, "stand-in until first use (imubio.run.runner._defer_iri_grammar)")

    def is_valid_syntax(term, value):
        if sys.modules.get(name) is stand_in:
            del sys.modules[name]
        return importlib.import_module(name).is_valid_syntax(term, value)

    stand_in.is_valid_syntax = is_valid_syntax
    sys.modules[name] = stand_in


_defer_iri_grammar()


# ------------------------------------------------------------------------ notebooks
def notebook_paths(folder: str | os.PathLike | None = None) -> list[Path]:
    """The suite's notebooks in reading order (their names start with a number)."""
    folder = Path(folder) if folder is not None else NOTEBOOKS
    paths = sorted(folder.glob("[0-9][0-9]_*.ipynb"))
    if not paths:
        raise ImubioError(f"no notebooks named NN_*.ipynb in {folder}")
    return paths


def notebook_kind(nb) -> str:
    """``"study"``, ``"cohort"`` or ``"fixed"``: what a notebook runs on (module notes)."""
    kind = nb.metadata.get("imubio", {}).get("runs_on")
    if kind is not None:
        if kind not in KINDS:
            raise ImubioError(f"notebook metadata imubio.runs_on is {kind!r}; use one of {KINDS}")
        return kind
    params = next((c.source for c in nb.cells if "parameters" in c.metadata.get("tags", [])), "")
    if re.search(r"^\s*study_path\s*=", params, re.M):
        return "study"
    if re.search(r"^\s*table_path\s*=", params, re.M):
        return "cohort"
    return "fixed"


#: The study's sets a study notebook may need (its metadata ``imubio.needs``).
STUDY_SETS = ("characterisation", "poses", "sit_to_stand")


def notebook_needs(nb) -> tuple[tuple[str, ...], str | None]:
    """What a study notebook needs: the study's sets (``imubio.needs`` in its metadata) and the
    chain it reports on (``imubio.alignment``: ``"static_poses"``, ``"motion"``, or None for either)."""
    meta = nb.metadata.get("imubio", {})
    return tuple(meta.get("needs", STUDY_SETS)), meta.get("alignment")


def study_notebooks(study, folder: str | os.PathLike | None = None) -> list[Path]:
    """The study notebooks (in order) that ``study`` supports: those whose sets it has and whose
    chain it runs (01 with a characterisation set; 02-04 and 07 with static poses and trials;
    the report 08 for trials aligned from motion).

    Raises
    ------
    RunError
        No notebook fits the study; the message says what each would need.
    """
    import nbformat

    has = {s for s in STUDY_SETS if getattr(study, s)}
    fits, wants = [], []
    for path in notebooks_of_kind("study", folder):
        needs, alignment = notebook_needs(nbformat.read(path, as_version=4))
        if set(needs) <= has and alignment in (None, study.alignment):
            fits.append(path)
        wants.append(f"{path.stem} needs [{'], ['.join(needs)}]" + (f" with {alignment}" if alignment else ""))
    if not fits:
        raise RunError(f"no notebook fits the study {study.name!r} (it has {sorted(has) or 'no sets'}, "
                       f"alignment {study.alignment}): " + "; ".join(wants))
    return fits


def session_notebooks(session, folder: str | os.PathLike | None = None) -> list[Path]:
    """The session notebooks (``runs_on: session``, in order) that ``session`` supports: those
    whose ``imubio.needs`` (``"joints"``) it has (09 for a session with ``[[joints]]``)."""
    import nbformat

    has = {"joints"} if session.joints else set()
    return [p for p in notebooks_of_kind("session", folder)
            if set(nbformat.read(p, as_version=4).metadata.get("imubio", {}).get("needs", ())) <= has]


def notebooks_of_kind(kind: str, folder: str | os.PathLike | None = None) -> list[Path]:
    """The notebooks (in order) that run on ``kind``."""
    import nbformat

    return [p for p in notebook_paths(folder) if notebook_kind(nbformat.read(p, as_version=4)) == kind]


def _clean_metadata(nb) -> None:
    """Keep only what JupyterLab needs to start the kernel (and our marker), so reruns match."""
    keep = {"imubio": nb.metadata["imubio"]} if "imubio" in nb.metadata else {}
    nb.metadata = {"kernelspec": dict(_KERNELSPEC), "language_info": dict(_LANGUAGE), **keep}
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
        cell.metadata.pop("papermill", None)


def _cell_label(nb, cell) -> str:
    """What a reader knows a code cell by: its first comment, else the heading above it, else
    its first line of code."""
    lines = [ln.strip() for ln in cell.source.splitlines() if ln.strip()]
    comment = next((ln.lstrip("# ").strip() for ln in lines if ln.startswith("#")), "")
    if comment:
        return f"'{comment[:70]}'"
    index = nb.cells.index(cell)
    heading = next((ln.lstrip("# ").strip() for c in reversed(nb.cells[:index]) if c.cell_type == "markdown"
                    for ln in c.source.splitlines() if ln.startswith("#")), "")
    if heading:
        return f"under '{heading[:70]}'"
    return f"`{lines[0][:70]}`" if lines else "an empty cell"


def _cell_failure(nb, name: str, err) -> str:
    """One paragraph: which notebook and code cell failed, with the error's type and message."""
    code = [c for c in nb.cells if c.cell_type == "code"]
    failed = next((i for i, c in enumerate(code)
                   if any(o.get("output_type") == "error" for o in c.get("outputs", []))), None)
    ename = getattr(err, "ename", type(err).__name__)
    evalue = _ANSI.sub("", str(getattr(err, "evalue", err))).strip()
    if failed is None:
        where = f"notebook {name} failed"
    else:
        where = f"notebook {name} failed in code cell {failed + 1} of {len(code)} ({_cell_label(nb, code[failed])})"
    hint = ""
    if ename == "AssertionError" and evalue.startswith("goals missed"):
        hint = ("\nThe goals (docs/goals.md) are the acceptance bar on the default twin; a study whose "
                "ground_truth is another twin or your own may miss one. Rerun with --record-goals to record "
                "them in results.json instead of stopping, or leave ground_truth out.")
    return f"{where}: {ename}: {evalue}{hint}"


class _Kernels:
    """The kernel managers of a run, so Ctrl-C can stop every one of them."""

    def __init__(self):
        self._lock = threading.Lock()
        self._live = set()
        self.stopping = False

    def add(self, km):
        with self._lock:
            if self.stopping:
                raise RunInterrupted("interrupted")
            self._live.add(km)

    def discard(self, km):
        with self._lock:
            self._live.discard(km)

    def stop_all(self):
        """Kill every live kernel's process group (each kernel runs in its own session).

        Killing, rather than asking the kernel manager from this thread (its event loop
        belongs to the executing thread), lets the executing thread see a dead kernel
        within its one-second poll and return.
        """
        with self._lock:
            self.stopping = True
            live = list(self._live)
        for km in live:
            proc = getattr(getattr(km, "provisioner", None), "process", None)
            if proc is None or proc.poll() is not None:
                continue
            with contextlib.suppress(OSError):
                os.killpg(proc.pid, signal.SIGKILL)
            with contextlib.suppress(OSError):
                proc.kill()


def _wait(futures: list[Future], return_when) -> None:
    """``concurrent.futures.wait`` in short slices: a Ctrl-C that the OS hands to another
    thread still reaches this one within half a second (a blocked lock would not see it)."""
    while True:
        _, pending = wait(futures, timeout=0.5, return_when=return_when)
        if not pending or (return_when == FIRST_EXCEPTION and any(
                f.done() and not f.cancelled() and f.exception() is not None for f in futures)):
            return


def _start_threads(fn, items: list, jobs: int, *, setup=None, teardown=None,
                   ready: threading.Event | None = None) -> tuple[list[Future], list[threading.Thread]]:
    """Run ``fn`` over ``items`` on ``jobs`` daemon threads; one ``Future`` an item, in order,
    and the threads (a thread ends after its ``teardown``).

    Each thread calls ``setup()`` once before its first item (a pool kernel's start, which
    may overlap other work: items are taken only once ``ready`` is set), then
    ``fn(item, state)`` with what ``setup`` returned, and ``teardown(state)`` when no item is
    left. Daemon threads, unlike ``ThreadPoolExecutor``'s, never hold up the interpreter's
    exit after a Ctrl-C, whatever a kernel connection is still waiting for.
    """
    futures = [Future() for _ in items]
    todo = queue.SimpleQueue()
    for pair in zip(items, futures, strict=True):
        todo.put(pair)

    def worker():
        state, error = None, None
        try:
            state = setup() if setup is not None else None
        except BaseException as err:  # noqa: BLE001 - handed to the items' futures below
            error = err
        if ready is not None:
            ready.wait()
        try:
            while True:
                try:
                    item, future = todo.get_nowait()
                except queue.Empty:
                    return
                if not future.set_running_or_notify_cancel():
                    continue
                if error is not None:
                    future.set_exception(error)
                    continue
                try:
                    future.set_result(fn(item, state))
                except BaseException as err:  # noqa: BLE001 - handed to the waiting thread
                    future.set_exception(err)
        finally:
            if teardown is not None and state is not None:
                with contextlib.suppress(Exception):
                    teardown(state)

    threads = [threading.Thread(target=worker, name=f"imubio-nb-{i}", daemon=True)
               for i in range(min(max(1, jobs), len(items)))]  # no items: no thread (and no kernel started)
    for thread in threads:
        thread.start()
    return futures, threads


def _join(threads: list[threading.Thread], timeout_s: float = 60) -> None:
    """Wait for ``threads`` to end (their kernels stopped and reaped), in short slices so a
    Ctrl-C still reaches this thread; a kernel that will not stop is left to ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    for thread in threads:
        while thread.is_alive() and time.monotonic() < deadline:
            thread.join(0.5)


#: Run in a pool kernel once it has started: the imports every study notebook's first cell
#: makes (numpy, pandas, matplotlib, the library), while the run computes its chain, and the
#: state a fresh kernel has, for :func:`imubio.run.kernel_state.restore` before each later notebook.
_KERNEL_WARM_UP = ("import imubio.report, imubio.chains.pipeline, imubio.run.kernel_state\n"
                   "imubio.run.kernel_state.snapshot()\nimubio.run.kernel_state.restore()")
_KERNEL_RESET = "import imubio.run.kernel_state\nimubio.run.kernel_state.restore({cwd!r})"


class _PoolKernel:
    """One kernel that executes notebooks in turn: started once, reset between notebooks.

    Every notebook keeps its own imports and runs as in a fresh kernel (the modules already
    imported aside): before each notebook but the first, the kernel closes its figures, puts
    back the state it started with and empties its namespace, history and execution counter
    (:mod:`imubio.run.kernel_state`). A kernel started for one notebook (:func:`execute`) is the
    same with one notebook.
    """

    def __init__(self, cwd: Path, env: dict | None, kernels: _Kernels | None, timeout_s: int = 1800):
        from jupyter_client.manager import AsyncKernelManager
        from jupyter_core.utils import run_sync

        self.timeout_s, self.kernels, self.used = timeout_s, kernels, False
        kernel_env = {**os.environ, **(env or {})}
        kernel_env.pop("PYDEVD_USE_FRAME_EVAL", None)
        self._sockets = tempfile.TemporaryDirectory(prefix="imubio-kernel-")
        # The async manager: its client waits for messages without blocking nbclient's loop, so
        # nbclient's once-a-second check sees a kernel that died (a blocking client waits forever).
        self.km = AsyncKernelManager(kernel_name=KERNEL, transport="ipc", ip=str(Path(self._sockets.name) / "k"))
        if kernels is not None:
            kernels.add(self.km)
        try:
            # as nbclient starts one: its history in memory, not in the user's IPython profile
            self.kc = run_sync(self._start)(kernel_env, cwd)
        except BaseException:
            self.close()
            raise

    async def _start(self, env: dict, cwd: Path):
        await self.km.start_kernel(env=env, cwd=str(cwd), extra_arguments=["--HistoryManager.hist_file=:memory:"])
        kc = self.km.client()
        kc.start_channels()
        await kc.wait_for_ready(timeout=60)
        kc.allow_stdin = False
        await self._quietly(kc, _KERNEL_WARM_UP)
        return kc

    async def _quietly(self, kc, code: str) -> None:
        """Run ``code`` in the kernel, not stored (silent, no history: the counter stays); a kernel
        that dies meanwhile is seen within a second, as nbclient sees it in a cell."""
        from nbclient.exceptions import DeadKernelError

        msg_id = kc.execute(code, silent=True, store_history=False)
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                reply = await kc.get_shell_msg(timeout=1)
            except queue.Empty:
                if not await self.km.is_alive():
                    raise DeadKernelError("Kernel died") from None
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no reply within {self.timeout_s} s") from None
                continue
            if reply["parent_header"].get("msg_id") == msg_id:
                break
        if reply["content"]["status"] != "ok":
            raise RunError(f"a run's kernel could not be prepared: {reply['content'].get('ename')}: "
                           f"{reply['content'].get('evalue')}")

    def run(self, nb, name: str, cwd: Path):
        """Execute ``nb`` (a prepared copy) in this kernel, as :func:`execute` describes."""
        from jupyter_core.utils import run_sync
        from nbclient import NotebookClient
        from nbclient.exceptions import CellExecutionError, DeadKernelError

        client = NotebookClient(nb, km=self.km, timeout=self.timeout_s, kernel_name=KERNEL,
                                record_timing=False, resources={"metadata": {"path": str(cwd)}})
        client.kc = self.kc  # this kernel's client, kept from notebook to notebook
        try:
            if self.used:
                run_sync(self._quietly)(self.kc, _KERNEL_RESET.format(cwd=str(cwd)))
            self.used = True
            client.execute()
        except CellExecutionError as err:
            raise RunError(_cell_failure(nb, name, err)) from None
        except (DeadKernelError, RuntimeError, TimeoutError, queue.Empty) as err:
            if self.kernels is not None and self.kernels.stopping:
                raise RunInterrupted("interrupted") from None
            raise RunError(f"notebook {name}: its kernel died ({type(err).__name__}: {err})") from None

    def close(self) -> None:
        """Stop the kernel (the client does not stop a kernel it was handed) and its sockets."""
        from jupyter_core.utils import run_sync

        if self.kernels is not None:
            self.kernels.discard(self.km)
        if getattr(self, "kc", None) is not None:
            with contextlib.suppress(Exception):
                self.kc.stop_channels()
        if self.km.has_kernel:
            with contextlib.suppress(Exception):
                run_sync(self.km.shutdown_kernel)(now=False)
        self._sockets.cleanup()


def prepared(nb, parameters: dict | None = None):
    """A copy of ``nb`` to execute: stored outputs cleared (none can pass for this run's), and
    ``parameters`` injected after the cell tagged ``parameters`` (papermill's convention)."""
    nb = copy.deepcopy(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    if parameters:
        from papermill.parameterize import parameterize_notebook

        nb.metadata.setdefault("papermill", {})
        for cell in nb.cells:  # papermill reads every cell's tags
            cell.metadata.setdefault("tags", [])
        nb = parameterize_notebook(nb, parameters, kernel_name=KERNEL, language="python")
        nb.metadata.pop("papermill", None)
        for cell in nb.cells:
            if not cell.metadata.get("tags"):
                cell.metadata.pop("tags", None)
            if "injected-parameters" in cell.metadata.get("tags", []):
                cell.id = INJECTED_ID  # papermill draws a random id: one a run keeps the file stable
    return nb


def _finished(nb):
    _clean_metadata(nb)
    coalesce_streams(nb)
    return nb


def execute(nb, name: str, cwd: Path, env: dict | None = None, parameters: dict | None = None,
            timeout_s: int = 1800, kernels: _Kernels | None = None):
    """Execute an in-memory notebook in a fresh kernel; return it with its outputs.

    Parameters
    ----------
    nb : nbformat.NotebookNode
        Executed as a copy; stored outputs are cleared first, so none can pass for this run's.
    name : str
        The notebook's file name, for messages.
    cwd : Path
        The kernel's working folder.
    env : dict, optional
        Variables set for the kernel on top of this process's environment
        (``IMUBIO_FIGURES``, ``IMUBIO_STUDY``).
    parameters : dict, optional
        Injected after the cell tagged ``parameters`` (papermill's convention).

    Raises
    ------
    RunError
        A cell raised: one paragraph naming the notebook, the cell and the error; or the
        kernel died (named with the notebook).
    """
    nb = prepared(nb, parameters)
    kernel = _PoolKernel(cwd, env, kernels, timeout_s)
    try:
        kernel.run(nb, name, cwd)
    finally:
        kernel.close()
    return _finished(nb)


def coalesce_streams(nb) -> None:
    """Merge consecutive stream outputs of a cell (stdout with stdout, stderr with stderr).

    How a kernel batches printed text into messages depends on timing, so one ``print``
    loop can come back as one output or as two; merged, the stored notebook is the same
    on every run (nbconvert's ``CoalesceStreamsPreprocessor``, which also applies ``\\r``).
    """
    from nbconvert.preprocessors import CoalesceStreamsPreprocessor

    CoalesceStreamsPreprocessor().preprocess(nb, {})


def _progress(total: int, desc: str, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="notebook", disable=not enabled, leave=True,
                file=sys.stderr, dynamic_ncols=True)


def execute_all(paths: list[Path], out_for, *, env: dict, parameters: dict | None, cwd_for,
                jobs: int = 1, progress: bool = True, html: bool = False, desc: str = "notebooks",
                prepare=None, extra=None):
    """Execute ``paths`` in turn in a pool of up to ``jobs`` kernels, writing each to ``out_for(path)``.

    Each kernel starts at once and executes one notebook after another, reset in between
    (:class:`_PoolKernel`): a run pays for a kernel's start and first imports once per kernel,
    not once per notebook. ``prepare``, if given, is called in this thread while the kernels
    start (the run's shared chain), and no notebook starts before it returns; ``extra``, if
    given, is called in this thread while the notebooks run (the run's own computation of
    results). Stops at the first failure; on Ctrl-C every kernel is stopped. Returns what
    ``extra`` returned.
    """
    import nbformat

    kernels = _Kernels()
    bar = _progress(len(paths), desc, progress)
    ready = threading.Event()
    exporter = _HtmlCopies() if html else None

    def one(path: Path, kernel: _PoolKernel):
        try:
            _one(path, kernel)
        except ImubioError:
            raise
        except Exception as err:  # not a cell's error: say which notebook, in one line
            raise RunError(f"notebook {path.name} could not be run: {type(err).__name__}: {err}") from None

    def _one(path: Path, kernel: _PoolKernel):
        start = time.perf_counter()
        nb = prepared(nbformat.read(path, as_version=4), parameters)
        kernel.run(nb, path.name, cwd_for(path))
        nb = _finished(nb)
        out = out_for(path)
        nbformat.write(nb, out)
        if exporter is not None:
            exporter.write(nb, out.with_suffix(".html"))
        bar.write(f"  {path.name}: done in {time.perf_counter() - start:.1f} s", file=sys.stderr) \
            if progress else None
        bar.update(1)

    first = cwd_for(paths[0]) if paths else Path.cwd()
    futures = []
    try:
        # The later notebooks of the chain do the most work: start them first, so that the
        # last one to finish is a short one (the order of the outputs does not depend on it).
        futures, threads = _start_threads(one, sorted(paths, reverse=True), jobs, ready=ready,
                                          setup=lambda: _PoolKernel(first, env, kernels),
                                          teardown=_PoolKernel.close)
        try:
            if prepare is not None:
                prepare()
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        finally:
            ready.set()
        extra_result = extra_error = None
        try:
            extra_result = extra() if extra is not None else None
        except ImubioError as err:
            # The notebooks meet the same bad input; let them say where (notebook and cell).
            extra_error = err
            _wait(futures, ALL_COMPLETED)
        _wait(futures, FIRST_EXCEPTION)
        failed = [f for f in futures if f.done() and f.exception() is not None]
        if failed:
            for f in futures:
                f.cancel()
            kernels.stop_all()
            wait(futures, timeout=60)
            errors = [f.exception() for f in failed if not isinstance(f.exception(), RunInterrupted)]
            raise (errors or [f.exception() for f in failed])[0]
        if extra_error is not None:
            raise RunError(f"computing the results: {type(extra_error).__name__}: {extra_error}")
        _join(threads)  # no kernel outlives the run (each is stopped after its last notebook)
        return extra_result
    except KeyboardInterrupt:
        for f in futures:
            f.cancel()
        kernels.stop_all()
        with contextlib.suppress(Exception, KeyboardInterrupt):
            wait(futures, timeout=3)  # daemon threads: a thread still waiting on a dead kernel does not block exit
        raise RunInterrupted("interrupted (Ctrl-C)") from None
    finally:
        bar.close()


_WARNING = re.compile(r"^(?:.*?:\d+: )?([A-Za-z]*Warning): (.*)$")


def notebook_warnings(nb) -> list[str]:
    """Every warning an executed notebook showed (its stderr), as ``"Category: message"``.

    The source file and line Python prefixes are dropped (they name this machine's paths).
    """
    found = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream" and out.get("name") == "stderr":
                for line in out.get("text", "").splitlines():
                    if (m := _WARNING.match(_ANSI.sub("", line).strip())):
                        found.append(f"{m.group(1)}: {m.group(2)}")
    return found


def write_html(nb, path: Path) -> None:
    """An HTML copy of an executed notebook (figures embedded), for sharing."""
    _HtmlCopies().write(nb, path)


class _HtmlCopies:
    """HTML copies of a run's notebooks by one exporter: its templates are compiled on the first
    copy (0.5 s of a copy's 0.8 s), then reused; one copy at a time (an exporter keeps state
    while it renders)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._exporter = None

    def write(self, nb, path: Path) -> None:
        with self._lock:
            if self._exporter is None:
                from nbconvert import HTMLExporter

                self._exporter = HTMLExporter()
            body, _ = self._exporter.from_notebook_node(nb)
        path.write_text(body, encoding="utf-8")


def default_jobs() -> int:
    """Notebooks run at once: the machine's cores, at most 4 (each kernel is one process)."""
    return max(1, min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                      else os.cpu_count() or 1))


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
