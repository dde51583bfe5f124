"""The documentation builds (warnings are errors, gallery included, offline) and works in
a real browser.

``sphinx-build -W --keep-going docs docs/_build/html`` must succeed within
:data:`BUILD_LIMIT`. Then every built page's internal links are checked (the file, and the
``#anchor`` in it), and headless Chromium (Debian's ``chromium`` and ``chromium-driver``,
driven by selenium) opens the index, a tutorial, a gallery page and an API page from a
local HTTP server. A page fails on a console error, an image that did not load or a broken
internal link; a screenshot of each is saved in ``docs/_build/html/_screenshots/`` (CI's
artefacts). Without Chromium the test fails saying how to install it; ``.ci/run``
installs it. :func:`test_the_browser_check_sees_broken_pages` shows the check failing on
a page with a missing image, a script error and a dead link.

In the slow lane (tests/conftest.py): the build runs part of the gallery (minutes).
"""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import subprocess
import sys
import threading
import time
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urljoin, urlparse

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / "docs" / "_build" / "html"
#: seconds: the issue's limit for the build, gallery included
BUILD_LIMIT = 600
PAGES = {"index": "index.html", "tutorial": "tutorials/first_world.html",
         "gallery": "auto_examples/ex01_free_space.html",
         "api": "reference/generated/femnav.solve.html"}
INSTALL = ("install it: apt-get install chromium chromium-driver (Debian's packages; "
           "pip's selenium drives them; .ci/run installs them when missing)")


# -- static checks over every page -----------------------------------------------------
class _Page(HTMLParser):
    """The ids, links and image sources of one HTML page."""

    def __init__(self):
        super().__init__()
        self.ids, self.links, self.images = set(), [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(a["id"])
        if tag == "a" and a.get("name"):
            self.ids.add(a["name"])
        if tag == "a" and a.get("href"):
            self.links.append(a["href"])
        if tag == "img" and a.get("src"):
            self.images.append(a["src"])


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8", errors="replace"))
    return page


def broken_links(root: Path) -> list[str]:
    """``"page: link"`` for every internal link or image of the site under ``root`` whose
    file does not exist, or whose ``#anchor`` is no id of its target."""
    pages, bad = {}, []
    for html in sorted(root.rglob("*.html")):
        pages[html] = _parse(html)
    for html, page in pages.items():
        for ref in page.links + page.images:
            url = urlparse(ref)
            if url.scheme or url.netloc or ref.startswith(("mailto:", "javascript:", "data:")):
                continue  # external: not checked (the build is offline)
            target = (html.parent / unquote(url.path)).resolve() if url.path else html
            if target.is_dir():
                target = target / "index.html"
            rel = f"{html.relative_to(root)}: {ref}"
            if not target.exists():
                bad.append(rel)
            elif url.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else _parse(target).ids
                if unquote(url.fragment) not in ids:
                    bad.append(rel + " (no such anchor)")
    return bad


# -- the browser -------------------------------------------------------------------------
def _browser():
    """Headless Chromium through chromedriver; fails (not skips) when either is missing."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not chromium or not driver:
        pytest.fail(f"Chromium {'and chromedriver are' if not chromium else 'driver is'} "
                    f"missing: {INSTALL}", pytrace=False)
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError as exc:
        pytest.fail(f"selenium cannot be imported ({exc}); it comes with the test extra: "
                    'pip install -e ".[test]"', pytrace=False)
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1280,1000", "--disable-extensions", "--no-first-run"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(executable_path=driver), options=opts)


class _Server:
    """A local HTTP server for a folder, on a free port, in a thread."""

    def __init__(self, folder: Path):
        handler = functools.partial(_QuietHandler, directory=str(folder))
        self.httpd = _QuietServer(("127.0.0.1", 0), handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()


class _QuietServer(http.server.ThreadingHTTPServer):
    def handle_error(self, request, client_address):
        pass  # a request the browser dropped (BrokenPipeError): not the page's fault


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


_LOAD_IMAGES = """
const done = arguments[arguments.length - 1];
const imgs = Array.from(document.images);
imgs.forEach(i => { if (i.loading === 'lazy') { i.loading = 'eager'; } });
const t0 = Date.now();
(function wait() {
  if (imgs.every(i => i.complete) || Date.now() - t0 > 15000) {
    done(imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.currentSrc || i.src));
  } else { setTimeout(wait, 100); }
})();
"""


def check_page(driver, url: str, screenshot: Path | None = None) -> list[str]:
    """Problems of the page at ``url``: console errors, images that did not load, and
    links to this site that answer with an error."""
    import urllib.error
    import urllib.request

    driver.get_log("browser")  # drop what earlier pages logged
    driver.get(url)
    for _ in range(100):
        if driver.execute_script("return document.readyState") == "complete":
            break
        time.sleep(0.1)
    driver.set_script_timeout(30)
    problems = [f"image did not load: {src}" for src in driver.execute_async_script(_LOAD_IMAGES)]
    time.sleep(0.3)  # late script errors
    problems += [f"console {e['level']}: {e['message']}" for e in driver.get_log("browser")
                 if e["level"] == "SEVERE"]
    hrefs = driver.execute_script(
        "return Array.from(document.querySelectorAll('a[href]')).map(a => a.href)")
    site = urlparse(url).netloc
    checked = set()
    for href in hrefs:
        target = urljoin(url, href).split("#")[0]
        if urlparse(target).netloc != site or target in checked:
            continue
        checked.add(target)
        try:
            urllib.request.urlopen(target, timeout=10).close()
        except (urllib.error.URLError, OSError) as exc:
            problems.append(f"broken link: {href} ({exc})")
    if screenshot is not None:
        screenshot.parent.mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(screenshot))
    return problems


# -- the tests ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def site():
    for module in ("sphinx", "myst_parser", "numpydoc", "sphinx_gallery", "furo"):
        try:
            __import__(module)
        except ImportError as exc:
            pytest.fail(f"{module} cannot be imported ({exc}); it comes with the test and docs "
                        'extras: pip install -e ".[test]"', pytrace=False)
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q",
                          str(ROOT / "docs"), str(BUILD)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=2 * BUILD_LIMIT)
    seconds = time.perf_counter() - t0
    assert run.returncode == 0, f"sphinx-build failed:\n{run.stdout[-3000:]}\n{run.stderr[-6000:]}"
    return BUILD, seconds


def test_docs_build_in_time_without_warnings(site):
    build, seconds = site
    assert seconds < BUILD_LIMIT, f"the docs took {seconds:.0f} s to build (limit {BUILD_LIMIT} s)"
    for page in PAGES.values():
        assert (build / page).exists(), page
    # the gallery ran: the executed examples have their figures
    assert list((build / "_images").glob("sphx_glr_ex01_free_space_*.png"))


def test_no_broken_internal_links(site):
    bad = broken_links(site[0])
    assert not bad, f"{len(bad)} broken internal links, e.g.:\n" + "\n".join(bad[:20])


def test_pages_in_a_real_browser(site):
    build = site[0]
    driver = _browser()
    try:
        with _Server(build) as server:
            problems = {name: check_page(driver, server.url + page,
                                         build / "_screenshots" / f"{name}.png")
                        for name, page in PAGES.items()}
    finally:
        driver.quit()
    bad = {k: v for k, v in problems.items() if v}
    assert not bad, f"pages with problems: {bad}"
    for name in PAGES:
        assert (build / "_screenshots" / f"{name}.png").stat().st_size > 10_000, name


def test_the_browser_check_sees_broken_pages(tmp_path):
    """The checks can fail: a page with a missing image, a script error and a dead link."""
    (tmp_path / "ok.png").write_bytes((ROOT / "examples" / "figures" / "demo.png").read_bytes())
    (tmp_path / "index.html").write_text(
        "<html><body><h1 id='top'>t</h1><img src='ok.png'><img src='missing.png'>"
        "<a href='nowhere.html'>x</a><a href='index.html#nope'>y</a>"
        "<script>undefinedFunction();</script></body></html>")
    assert sorted(broken_links(tmp_path)) == ["index.html: index.html#nope (no such anchor)",
                                              "index.html: missing.png",
                                              "index.html: nowhere.html"]
    driver = _browser()
    try:
        with _Server(tmp_path) as server:
            problems = check_page(driver, server.url + "index.html", tmp_path / "shot.png")
    finally:
        driver.quit()
    text = "\n".join(problems)
    assert "image did not load" in text and "missing.png" in text, text
    assert "undefinedFunction" in text, text
    assert "broken link: " in text and "nowhere.html" in text, text
    assert "ok.png" not in text.replace("missing.png", ""), text
    assert (tmp_path / "shot.png").stat().st_size > 1000
