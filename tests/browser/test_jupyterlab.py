"""Open every notebook in JupyterLab, in headless Chromium, and press Run All.

What a user does after ``make lab``: open a notebook, Run → Run All Cells, read. This
test does exactly that and checks what they would see: the notebook opens on its kernel
(no "Select Kernel" dialog), the run finishes (every code cell gets its execution
count), no cell shows an error or anything on stderr (warnings go there), and every
figure is an image the browser has decoded. A full screenshot of each notebook goes to
``build/screenshots/<notebook>.png``, whether the test passes or not.

Run it with ``make test-browser`` (``IMUBIO_BROWSER=1``; see conftest.py). It needs
Debian's ``chromium`` (``.ci/install_chromium.sh``); Playwright drives it through
``executable_path`` because Playwright's own browser download does not work here.
Without Chromium the test skips, except in CI (``CI=true``), where it fails.

The server never touches the committed files: it serves a temporary copy of the
notebooks folder, with autosave off, and the notebooks find the study through
``IMUBIO_STUDY`` (absolute path of data/study.toml) and write figures to the temporary
folder named by ``IMUBIO_FIGURES``. Environment knobs for development:
``IMUBIO_NOTEBOOKS_DIR`` (another notebooks folder), ``IMUBIO_FIGURELESS_NOTEBOOKS``
(comma-separated names allowed to show no figure; none of the suite's are),
``IMUBIO_BROWSER_TIMEOUT`` (seconds per notebook run, default 600).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import psutil
import pytest

REPO = Path(__file__).resolve().parents[2]
NOTEBOOKS_DIR = Path(os.environ.get("IMUBIO_NOTEBOOKS_DIR") or REPO / "notebooks")
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
SCREENSHOTS = REPO / "build" / "screenshots"
STUDY = REPO / "data" / "study.toml"
FIGURELESS = {n for n in os.environ.get("IMUBIO_FIGURELESS_NOTEBOOKS", "").split(",") if n}

IN_CI = os.environ.get("CI") == "true"
RUN_TIMEOUT_S = float(os.environ.get("IMUBIO_BROWSER_TIMEOUT", "600"))
OPEN_TIMEOUT_S = 120.0  # page load + kernel start, on 2 busy cores
SERVER_TIMEOUT_S = 90.0

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
VIEWPORT = {"width": 1280, "height": 900}
MAX_SCREENSHOT_HEIGHT = 16000  # px; a longer notebook is cut at the bottom

# JupyterLab user settings for the test server: no news prompt or update check (they
# would pop up a toast and reach the network), no autosave (Run All marks the notebook
# dirty), every cell attached to the DOM (the default windowing leaves off-screen cells
# out, and they could not be checked), and the extension manager off (it queries PyPI).
LAB_SETTINGS = {
    "@jupyterlab/apputils-extension/notification": {"fetchNews": "false", "checkForUpdates": False},
    "@jupyterlab/docmanager-extension/plugin": {"autosave": False},
    "@jupyterlab/notebook-extension/tracker": {"windowingMode": "none"},
    "@jupyterlab/extensionmanager-extension/plugin": {"enabled": False},
}


# --------------------------------------------------------------------------- browser


def _chromium() -> str:
    """Path of Debian's chromium; skip (fail in CI) when there is none."""
    for candidate in ("/usr/bin/chromium", shutil.which("chromium")):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    message = (
        "no Chromium found (/usr/bin/chromium or `chromium` on PATH): the JupyterLab "
        "browser test needs it. Install it with `.ci/install_chromium.sh` "
        "(Debian: apt-get install chromium)."
    )
    if IN_CI:
        pytest.fail(message + " CI=true, so this is a failure, not a skip.")
    pytest.skip(message)


@pytest.fixture(scope="module")
def browser():
    executable = _chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        # launch() gives every run a fresh temporary profile (user-data dir).
        chromium = playwright.chromium.launch(
            executable_path=executable, headless=True, args=CHROMIUM_ARGS
        )
        try:
            yield chromium
        finally:
            chromium.close()


# ------------------------------------------------------------------------ the server


@dataclass
class Lab:
    url: str  # ends with "/"
    root: Path  # the temporary folder the server works in
    log: Path

    def log_tail(self, n: int = 40) -> str:
        lines = self.log.read_text(encoding="utf-8", errors="replace").splitlines()
        return "\n".join(lines[-n:])


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.glob("*.ipynb")}


def _stop(proc: subprocess.Popen) -> None:
    """SIGTERM the server (it shuts its kernels down), then kill whatever is left."""
    try:
        children = psutil.Process(proc.pid).children(recursive=True)
    except psutil.NoSuchProcess:
        children = []
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # its own session: only what we started
            except ProcessLookupError:
                pass
            proc.wait(timeout=10)
    _, alive = psutil.wait_procs(children, timeout=10)
    for child in alive:
        try:
            child.kill()
        except psutil.NoSuchProcess:
            pass


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """JupyterLab from this venv on a free loopback port, no token, on a copy of notebooks/."""
    root = tmp_path_factory.mktemp("jupyterlab")
    served = root / "notebooks"
    shutil.copytree(NOTEBOOKS_DIR, served, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    if (REPO / "data").is_dir():
        (root / "data").symlink_to(REPO / "data")  # so ../data resolves as in the repo
    figures = root / "figures"
    figures.mkdir()
    settings = root / "lab-settings"
    for name, values in LAB_SETTINGS.items():
        path = settings / f"{name}.jupyterlab-settings"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values), encoding="utf-8")

    env = {k: v for k, v in os.environ.items() if not k.startswith(("JUPYTER", "MPLBACKEND"))}
    env.update(
        JUPYTER_CONFIG_DIR=str(root / "config"),  # no user config, no user kernels
        JUPYTER_DATA_DIR=str(root / "data-dir"),
        JUPYTER_RUNTIME_DIR=str(root / "runtime"),
        JUPYTERLAB_SETTINGS_DIR=str(settings),
        JUPYTERLAB_WORKSPACES_DIR=str(root / "workspaces"),
        IMUBIO_STUDY=str(STUDY),
        IMUBIO_FIGURES=str(figures),
    )
    port = _free_port()
    cmd = [
        sys.executable, "-m", "jupyterlab",
        "--no-browser",
        "--ServerApp.ip=127.0.0.1",
        f"--ServerApp.port={port}",
        "--ServerApp.port_retries=0",
        "--IdentityProvider.token=",
        "--PasswordIdentityProvider.hashed_password=",
        f"--ServerApp.root_dir={served}",
        "--LabApp.extension_manager=readonly",
    ]
    if os.geteuid() == 0:  # CI containers run as root; jupyter refuses without this
        cmd.append("--allow-root")
    log = root / "server.log"
    before = _digest(NOTEBOOKS_DIR)
    with open(log, "wb") as log_file:
        proc = subprocess.Popen(
            cmd, cwd=root, env=env, stdout=log_file, stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    server = Lab(url=f"http://127.0.0.1:{port}/", root=root, log=log)
    try:
        deadline = time.monotonic() + SERVER_TIMEOUT_S
        while True:
            if proc.poll() is not None:
                pytest.fail(f"JupyterLab exited with code {proc.returncode}:\n{server.log_tail()}")
            try:
                with urllib.request.urlopen(server.url + "api/status", timeout=2) as r:
                    if r.status == 200:
                        break
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"JupyterLab did not answer /api/status in {SERVER_TIMEOUT_S:.0f} s:"
                            f"\n{server.log_tail()}")
            time.sleep(0.25)
        yield server
    finally:
        _stop(proc)
    assert _digest(NOTEBOOKS_DIR) == before, "the committed notebooks changed during the test"


# ---------------------------------------------------------------------- page helpers

_PANEL = ".jp-NotebookPanel"

_STATE_JS = """() => {
  const panel = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden)');
  if (!panel) return null;
  const ind = panel.querySelector('.jp-Notebook-ExecutionIndicator');
  const name = panel.querySelector('.jp-KernelName');
  const cells = Array.from(panel.querySelectorAll('.jp-Notebook .jp-CodeCell')).map((c, i) => ({
    prompt: (c.querySelector('.jp-InputPrompt') || {textContent: ''}).textContent.trim(),
    source: (c.querySelector('.jp-InputArea-editor .cm-content') || {textContent: ''}).textContent,
  }));
  return {
    status: ind ? ind.getAttribute('data-status') : null,
    kernel: name ? name.textContent.trim() : null,
    dialog: (document.querySelector('.jp-Dialog') || {innerText: null}).innerText,
    cells: cells,
  };
}"""

# Set a flag as soon as any cell of the notebook shows [*] (queued or running): Run All
# has taken effect. A short notebook may finish before a poll would ever see it busy.
_WATCH_JS = """() => {
  window.__imubioStarted = false;
  const nb = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook');
  const seen = () => Array.from(nb.querySelectorAll('.jp-InputPrompt'))
                          .some(p => p.textContent.includes('*'));
  const obs = new MutationObserver(() => {
    if (seen()) { window.__imubioStarted = true; obs.disconnect(); }
  });
  obs.observe(nb, {subtree: true, childList: true, characterData: true});
}"""

_DONE_JS = """() => {
  if (!window.__imubioStarted) return false;
  const panel = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden)');
  const ind = panel.querySelector('.jp-Notebook-ExecutionIndicator');
  const busy = Array.from(panel.querySelectorAll('.jp-InputPrompt'))
                    .some(p => p.textContent.includes('*'));
  return !busy && ind && ind.getAttribute('data-status') === 'idle';
}"""

_OUTPUTS_JS = """() => {
  const panel = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden)');
  return Array.from(panel.querySelectorAll('.jp-Notebook .jp-CodeCell')).map((c, i) => {
    const outs = Array.from(c.querySelectorAll('.jp-OutputArea-output'));
    const text = (mime) => outs.filter(o => o.getAttribute('data-mime-type') === mime)
                               .map(o => o.innerText.slice(0, 3000));
    return {
      index: i,
      prompt: (c.querySelector('.jp-InputPrompt') || {textContent: ''}).textContent.trim(),
      errors: text('application/vnd.jupyter.error'),
      stderr: text('application/vnd.jupyter.stderr'),
      plain: text('text/plain'),
      images: Array.from(c.querySelectorAll('.jp-OutputArea-output img')).map(img => ({
        complete: img.complete, width: img.naturalWidth, height: img.naturalHeight,
      })),
    };
  });
}"""

_IMAGES_LOADED_JS = """() => Array.from(document.querySelectorAll(
  '.jp-NotebookPanel:not(.lm-mod-hidden) .jp-OutputArea-output img')).every(i => i.complete)"""

# The notebook scrolls inside its panel, so a "full page" screenshot of JupyterLab is
# just the viewport: measure how much the notebook scrolls and grow the viewport by that.
_OVERFLOW_JS = """() => {
  const panel = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden)');
  let extra = 0;
  for (const el of panel.querySelectorAll('*')) {
    if (el.clientHeight > 0 && el.scrollHeight > el.clientHeight + 1) {
      const style = getComputedStyle(el).overflowY;
      if (style === 'auto' || style === 'scroll') extra = Math.max(extra, el.scrollHeight - el.clientHeight);
    }
  }
  return extra;
}"""

_SHUTDOWN_KERNELS_JS = """async (base) => {
  const m = document.cookie.match(/(?:^|; )_xsrf=([^;]*)/);
  const headers = m ? {'X-XSRFToken': decodeURIComponent(m[1])} : {};
  const sessions = await (await fetch(base + 'api/sessions')).json();
  let done = 0;
  for (const s of sessions) {
    const r = await fetch(base + 'api/sessions/' + s.id, {method: 'DELETE', headers});
    if (r.ok) done += 1;
  }
  return [sessions.length, done];
}"""


def _screenshot(page, notebook: Path) -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    path = SCREENSHOTS / f"{notebook.stem}.png"
    try:
        extra = int(page.evaluate(_OVERFLOW_JS) or 0)
        height = min(VIEWPORT["height"] + extra, MAX_SCREENSHOT_HEIGHT)
        page.set_viewport_size({"width": VIEWPORT["width"], "height": height})
        page.wait_for_timeout(500)  # let JupyterLab relayout
    except Exception:  # a screenshot of whatever is there beats none
        pass
    page.screenshot(path=str(path), full_page=True)
    return path


def _wait_open(page, notebook: Path) -> None:
    """Wait until the notebook is on an idle kernel; a kernel dialog is a failure."""
    deadline = time.monotonic() + OPEN_TIMEOUT_S
    state = None
    while time.monotonic() < deadline:
        state = page.evaluate(_STATE_JS)
        if state and state["dialog"]:
            dialog = " / ".join(line.strip() for line in state["dialog"].splitlines() if line.strip())
            pytest.fail(
                f"{notebook.name} opened on a dialog instead of its kernel: "
                f"{dialog!r}. A 'Select Kernel' dialog means "
                "metadata.kernelspec is missing (see test_notebook_metadata.py)."
            )
        if state and state["status"] == "idle" and state["kernel"] not in (None, "", "No Kernel"):
            return
        page.wait_for_timeout(250)
    pytest.fail(f"{notebook.name}: kernel not idle {OPEN_TIMEOUT_S:.0f} s after opening "
                f"(last state {state and {k: state[k] for k in ('status', 'kernel')}})")


def _run_all_from_menu(page) -> None:
    page.evaluate(_WATCH_JS)
    run_label = page.locator(".lm-MenuBar-itemLabel", has_text=re.compile(r"^Run$"))
    page.locator(".lm-MenuBar-item", has=run_label).click()
    all_label = page.locator(".lm-Menu-itemLabel", has_text=re.compile(r"^Run All Cells$"))
    page.locator(".lm-Menu .lm-Menu-item", has=all_label).click()


# ----------------------------------------------------------------------------- tests


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs_in_jupyterlab(browser, lab, notebook):
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.set_default_timeout(OPEN_TIMEOUT_S * 1000)
    try:
        url = f"{lab.url}lab/tree/{urllib.parse.quote(notebook.name)}?reset"  # fresh workspace
        page.goto(url, wait_until="domcontentloaded")
        page.wait_for_selector(_PANEL)
        _wait_open(page, notebook)

        t0 = time.monotonic()
        _run_all_from_menu(page)
        finished = True
        try:
            page.wait_for_function(_DONE_JS, timeout=RUN_TIMEOUT_S * 1000, polling=250)
        except Exception:  # playwright's TimeoutError
            finished = False
        if not finished:
            pytest.fail(f"{notebook.name}: Run All did not finish in {RUN_TIMEOUT_S:.0f} s "
                        f"(a cell still shows [*] or the kernel is busy); server log:\n"
                        f"{lab.log_tail(15)}")
        run_s = time.monotonic() - t0
        try:
            page.wait_for_function(_IMAGES_LOADED_JS, timeout=30_000)
        except Exception:
            pass  # reported below, per image
        print(f"{notebook.name}: Run All took {run_s:.1f} s")

        state = page.evaluate(_STATE_JS)
        cells = page.evaluate(_OUTPUTS_JS)
        problems = []
        for cell, src in zip(cells, state["cells"], strict=True):
            where = f"code cell {cell['index'] + 1} {cell['prompt']}"
            # JupyterLab renders an exception's traceback with the stderr MIME type too.
            for err in cell["errors"] + cell["stderr"]:
                what = "shows an error" if "Traceback" in err else "wrote to stderr (a warning?)"
                problems.append(f"{where} {what}:\n{err}")
            if src["source"].strip() and not cell["prompt"].strip("[]: ").isdigit():
                problems.append(f"{where} did not run (prompt {cell['prompt']!r})")
            for img in cell["images"]:
                if not (img["complete"] and img["width"] > 0 and img["height"] > 0):
                    problems.append(f"{where} has an image that did not render: {img}")
            if not cell["images"] and any("<Figure size" in t for t in cell["plain"]):
                problems.append(f"{where} shows a figure as text, not an image "
                                "(non-inline matplotlib backend?)")
        n_images = sum(len(c["images"]) for c in cells)
        if n_images == 0 and notebook.name not in FIGURELESS:
            problems.append("the notebook shows no figure at all")
        assert not problems, f"{notebook.name} after Run All:\n" + "\n\n".join(problems)
    finally:
        try:
            shot = _screenshot(page, notebook)
            print(f"screenshot: {shot}")
        finally:
            try:
                page.evaluate(_SHUTDOWN_KERNELS_JS, lab.url)  # free the CPU for the next one
            except Exception:
                pass  # the server's shutdown stops any kernel left
            context.close()
