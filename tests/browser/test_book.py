"""Open the built book (``make book`` → ``build/book/``) in headless Chromium and read every page.

What a reader of the static site sees: starting from ``index.html`` and following the
site's own links, every page the build wrote is reached; on each, every equation has been
typeset by MathJax (served from the build itself: any request that leaves the loopback
server is refused and counted as a failure), every image is decoded (``naturalWidth > 0``),
and the console shows no error. The site is served by a throwaway HTTP server on a free
loopback port, so the pages load as they would from any web server.

Run with ``make test-browser`` after ``make book`` (``IMUBIO_BROWSER=1``; see conftest.py).
No ``build/book``: the test skips, except in CI (``CI=true``), where it fails; so does a
missing Chromium (``.ci/install_chromium.sh``). ``IMUBIO_BOOK_DIR`` points it at another build.
"""

from __future__ import annotations

import functools
import http.server
import os
import re
import threading
import urllib.parse
from pathlib import Path

import pytest

from tests.browser.test_jupyterlab import CHROMIUM_ARGS, IN_CI, VIEWPORT, _chromium, _free_port

REPO = Path(__file__).resolve().parents[2]
BOOK = Path(os.environ.get("IMUBIO_BOOK_DIR") or REPO / "build" / "book")
PAGE_TIMEOUT_MS = 60_000  # a notebook page with its figures, on 2 busy cores
# Sphinx's own index pages: built, but only linked when the book has index entries.
UNLINKED_OK = {"genindex.html", "search.html"}

# Every math node Sphinx wrote, and whether MathJax replaced its TeX by typeset output.
_MATH_JS = """() => {
  const nodes = Array.from(document.querySelectorAll('span.math.nohighlight, div.math.nohighlight'));
  return {
    total: nodes.length,
    typeset: nodes.filter(n => n.querySelector('.MathJax_SVG, .MathJax_SVG_Display, .MathJax, mjx-container')).length,
    errors: Array.from(document.querySelectorAll('.merror, .noError, [data-mjx-error]'))
                 .map(e => e.textContent.slice(0, 200)),
    raw: nodes.filter(n => !n.querySelector('script[type^="math/tex"]') && /\\\\[(\\[]/.test(n.textContent))
              .map(n => n.textContent.slice(0, 120)),
  };
}"""

# Resolve once MathJax has finished its queue (no-op on pages without MathJax).
_MATHJAX_DONE_JS = """() => new Promise(resolve => {
  if (!window.MathJax || !window.MathJax.Hub) { resolve(false); return; }
  window.MathJax.Hub.Queue(() => resolve(true));
})"""

_IMAGES_JS = """() => Array.from(document.images).map(i => ({
  src: i.getAttribute('src'), complete: i.complete, width: i.naturalWidth,
}))"""

_LINKS_JS = """() => Array.from(document.querySelectorAll('a[href]')).map(a => a.href)"""


_REFRESH = re.compile(r'http-equiv="refresh"\s+content="\d+;\s*url=([^"]+)"', re.IGNORECASE)


def _page_files(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*.html")
            if not p.relative_to(root).parts[0].startswith("_")}


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):  # keep pytest's output to the failures
        pass


@pytest.fixture(scope="module")
def site():
    """``build/book`` over HTTP on a free loopback port; yields the base URL."""
    if not (BOOK / "index.html").is_file():
        message = f"no built book at {BOOK}: run `make book` first"
        if IN_CI:
            pytest.fail(message + " (CI=true: .ci/run runs make book before make test-browser)")
        pytest.skip(message)
    port = _free_port()
    handler = functools.partial(_QuietHandler, directory=str(BOOK))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", port), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{port}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)


@pytest.fixture(scope="module")
def browser():
    executable = _chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=executable, headless=True, args=CHROMIUM_ARGS)
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture(scope="module")
def pages(site, browser):
    """Crawl the book from index.html: per page (path relative to the site) what was seen."""
    context = browser.new_context(viewport=VIEWPORT)
    outside: list[str] = []

    def route(r):  # the book must not need the network: refuse and record anything else
        if r.request.url.startswith(site):
            r.continue_()
        else:
            outside.append(r.request.url)
            r.abort()

    context.route("**/*", route)
    page = context.new_page()
    seen: dict[str, dict] = {}
    queue = ["index.html"]
    try:
        while queue:
            path = queue.pop(0)
            if path in seen:
                continue
            errors: list[str] = []
            failed: list[str] = []
            on_console = lambda m, errors=errors: errors.append(m.text) if m.type == "error" else None  # noqa: E731
            on_error = lambda e, errors=errors: errors.append(str(e))  # noqa: E731
            on_response = lambda r, failed=failed: failed.append(f"{r.status} {r.url}") if r.status >= 400 else None  # noqa: E731
            page.on("console", on_console)
            page.on("pageerror", on_error)
            page.on("response", on_response)
            page.goto(site + path, wait_until="load", timeout=PAGE_TIMEOUT_MS)
            redirect = _REFRESH.search((BOOK / path).read_text(encoding="utf-8", errors="replace"))
            if redirect:  # index.html: a meta refresh to the root page; follow it as a reader would
                target = urllib.parse.urljoin(site + path, redirect.group(1))
                page.wait_for_url(target, wait_until="load", timeout=PAGE_TIMEOUT_MS)
            landed = urllib.parse.urlparse(page.url).path.lstrip("/") or "index.html"
            mathjax = page.evaluate(_MATHJAX_DONE_JS)
            record = {"landed": landed, "mathjax": mathjax, "math": page.evaluate(_MATH_JS),
                      "images": page.evaluate(_IMAGES_JS), "errors": errors, "failed": failed,
                      "title": page.title()}
            for event, handler in (("console", on_console), ("pageerror", on_error), ("response", on_response)):
                page.remove_listener(event, handler)
            seen[path] = record
            seen.setdefault(landed, record)  # index.html redirects to the root page
            for href in page.evaluate(_LINKS_JS):
                parts = urllib.parse.urlparse(href)
                if not href.startswith(site) or not parts.path.endswith(".html"):
                    continue
                target = parts.path.lstrip("/")
                if target not in seen and target not in queue:
                    queue.append(target)
    finally:
        context.close()
    return {"pages": seen, "outside": outside}


def test_book_every_page_is_reachable_from_the_index(pages):
    built = _page_files(BOOK)
    reached = set(pages["pages"])
    assert len(built) >= 10, f"the book has only {sorted(built)}"
    missing = built - reached - UNLINKED_OK
    assert not missing, f"pages the build wrote that no link from index.html reaches: {sorted(missing)}"
    dead = reached - built
    assert not dead, f"links to pages the build did not write: {sorted(dead)}"
    for path in ("README.html", "notebooks/04_sit_to_stand_comparison.html", "docs/goals.html"):
        assert path in reached


def test_book_equations_are_typeset(pages):
    with_math = {p: r["math"] for p, r in pages["pages"].items() if r["math"]["total"]}
    # The notebooks carry the paper's equations ($...$ and $$...$$): they must be on the site.
    assert any(p.startswith("notebooks/") for p in with_math), "no page of the book has an equation"
    assert sum(m["total"] for m in with_math.values()) >= 20
    for path, math in with_math.items():
        assert pages["pages"][path]["mathjax"], f"{path}: has equations but MathJax did not run"
        assert math["typeset"] == math["total"], \
            f"{path}: {math['total'] - math['typeset']} of {math['total']} equations not typeset"
        assert not math["errors"], f"{path}: MathJax could not typeset: {math['errors']}"


def test_book_figures_are_rendered(pages):
    figures = 0
    for path, record in pages["pages"].items():
        broken = [i["src"] for i in record["images"] if not (i["complete"] and i["width"] > 0)]
        assert not broken, f"{path}: images not decoded: {broken}"
        if path.startswith("notebooks/"):
            assert record["images"], f"{path}: a notebook page without figures"
            figures += len(record["images"])
    assert figures >= 20  # Fig. 3 and the rest, as stored in the notebooks


def test_book_has_no_console_errors_or_failed_requests(pages):
    assert not pages["outside"], f"the book reached outside its own server: {sorted(set(pages['outside']))[:10]}"
    for path, record in pages["pages"].items():
        assert not record["errors"], f"{path}: console errors: {record['errors'][:5]}"
        assert not record["failed"], f"{path}: failed requests: {record['failed'][:5]}"
