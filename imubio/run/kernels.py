"""Executing notebooks: one with its parameters, or many in a pool of kernels reused in turn
(:mod:`imubio.run.kernel_state` resets a kernel between two), each with its HTML copy.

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
import signal
import sys
import tempfile
import threading
import time
from concurrent.futures import ALL_COMPLETED, FIRST_EXCEPTION, Future, wait
from pathlib import Path

from imubio.errors import ImubioError
from imubio.files.run_folders import RunError, RunInterrupted

KERNEL = "python3"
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


