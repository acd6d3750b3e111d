"""The book pipeline on a clean checkout, and a real-browser check of the built HTML book.

``make book PROFILE=smoke`` runs in a copy of the committed tree (the project's .venv is linked
in), so the test sees what a fresh clone would, with one exception: the finished runs of the
repository's smoke cache (``results/smoke``, ignored by git and keyed by each config's hash) are
copied in, and the runs the build trains are copied back, so that the build and the notebooks'
nbval pass train each smoke run once per machine. A clean clone (CI's) has no cache: there the
build trains every run, as a user's first ``make book PROFILE=smoke`` does. The built book is
then opened page by page in headless Chromium: every image must load, the results pages must hold tables, and no internal
link may be broken. A screenshot of the results page is kept in the repository's ``_build/``,
with the build's own log (``_build/smoke-book.log``: how long each step took).

``SAFECL_BOOK_HTML=<folder>`` runs the same checks on a book built already (the paper-scale
book, say, with or without the authors' logs: ``SAFECL_BOOK_HTML=_build/html pytest
tests/test_book.py``) instead of building the smoke book.
"""

from __future__ import annotations

import http.server
import os
import re
import shutil
import subprocess
import threading
from functools import partial
from pathlib import Path
from urllib.parse import urljoin, urlparse

import pytest

from safecl import reference

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.slow, pytest.mark.timeout(1800)]  # the build: minutes, more when loaded
BUILT = os.environ.get("SAFECL_BOOK_HTML")
"""A book built already, checked in place of the smoke book this module builds."""


def _published_logs_or_none() -> Path | None:
    try:
        return reference.find_logs()
    except reference.ReferenceLogsError:
        return None


@pytest.fixture(scope="module")
def built_book(tmp_path_factory) -> Path:
    if BUILT:
        html = Path(BUILT).resolve()
        assert (html / "index.html").exists(), f"SAFECL_BOOK_HTML={BUILT}: no index.html there"
        return html
    checkout = tmp_path_factory.mktemp("checkout") / "safecl"
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                           capture_output=True, text=True, check=True).stdout.split()
    for name in files:
        if (ROOT / name).is_file():
            (checkout / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, checkout / name)
    (checkout / ".venv").symlink_to(ROOT / ".venv")
    (checkout / "results" / "smoke").mkdir(parents=True, exist_ok=True)
    _copy_finished_runs(ROOT / "results" / "smoke", checkout / "results" / "smoke")
    env = dict(os.environ)
    logs = _published_logs_or_none()
    if logs is not None:
        # the copy has no ../shared/ beside it: hand it the mirror as a user would
        env[reference.ENV_MIRROR] = str(logs)
    result = subprocess.run(["make", "book", "PROFILE=smoke"], cwd=checkout, capture_output=True,
                            text=True, timeout=1500, stdin=subprocess.DEVNULL, env=env)
    (ROOT / "_build").mkdir(exist_ok=True)
    (ROOT / "_build" / "smoke-book.log").write_text(result.stdout + result.stderr)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    index = checkout / "_build" / "html" / "index.html"
    assert index.exists() and str(index) in result.stdout
    _copy_finished_runs(checkout / "results" / "smoke", ROOT / "results" / "smoke")
    return checkout / "_build" / "html"


def _copy_finished_runs(source: Path, target: Path) -> None:
    """Copy each finished run folder of ``source`` to the same place under ``target`` where
    ``target`` has no such folder (the smoke cache, in and out of the build's checkout)."""
    from safecl.runfolder import run_status

    if not source.is_dir():
        return
    for status in source.rglob("status.json"):
        run = status.parent
        copy = target / run.relative_to(source)
        if run_status(run)["state"] == "finished" and not copy.exists():
            shutil.copytree(run, copy, ignore=shutil.ignore_patterns(".lock", ".grid.lock"))


def test_pipeline_builds_every_chapter(built_book):
    for page in ("index", "book/method", "book/specification", "book/generated/tasks",
                 "book/generated/results_halfcheetah", "book/generated/results_ant",
                 "book/generated/watch", "book/generated/lambda_study",
                 "book/generated/working_ewc", "book/generated/performance", "book/reproducing"):
        assert (built_book / f"{page}.html").exists(), page
    text = (built_book / "book" / "generated" / "results_halfcheetah.html").read_text()
    # The chapter names the scale it was built at and the runs it read (rendered output, not the
    # hidden source cells, which spell the same words in code).
    profile = r"\w+" if BUILT else "smoke"
    assert re.search(rf"Scale:</strong>\s*profile {profile}:", text), f"no 'Scale: profile {profile}' line"
    assert re.search(rf'<span class="pre">results/{profile}</span>', text)


def test_every_chapter_is_complete_and_shows_no_machine_path(built_book):
    checkout = built_book.parents[1]
    files = {p.relative_to(built_book).as_posix(): p.read_text(errors="replace")
             for p in built_book.rglob("*") if p.suffix in (".html", ".ipynb", ".md", ".txt")}
    leaked = sorted(name for name, text in files.items() if str(checkout) in text)
    assert not leaked, f"pages showing this machine's checkout path: {leaked}"
    if BUILT:
        pytest.skip("a book built already: whether it had the authors' logs is its own")
    if _published_logs_or_none() is None:
        pytest.skip(f"published logs not found, the comparisons are left out: {reference.HOW_TO_GET}")
    note = re.compile(r"<em>[^<]*not available here")  # a rendered note, not the cell's source
    incomplete = sorted(name for name, text in files.items()
                        if name.endswith(".html") and note.search(text))
    assert not incomplete, f"chapters without their comparisons: {incomplete}"


def _chrome(*extra_flags: str):
    chromium, driver_path = shutil.which("chromium"), shutil.which("chromedriver")
    if not (chromium and driver_path):
        pytest.skip("chromium and chromedriver are not installed (make test installs them)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})  # the console, for its errors
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-quic", "--no-first-run", "--disable-component-update", "--disable-sync",
                 "--window-size=1280,1600", *extra_flags):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(driver_path), options=options)


@pytest.fixture(scope="module")
def browser():
    driver = _chrome()
    yield driver
    driver.quit()


@pytest.fixture()
def offline_browser():
    """Chromium with networking off: no host name resolves, and the page's network is offline."""
    driver = _chrome("--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=http://127.0.0.1:9")
    driver.execute_cdp_cmd("Network.enable", {})
    driver.execute_cdp_cmd("Network.emulateNetworkConditions", {
        "offline": True, "latency": 0, "downloadThroughput": 0, "uploadThroughput": 0})
    yield driver
    driver.quit()


def formulas_typeset(driver, page: Path, timeout: float = 30.0) -> tuple[int, int, str]:
    """Open ``page`` (a file) and wait for MathJax: (formulas, typeset formulas, page text)."""
    from selenium.common.exceptions import TimeoutException
    from selenium.webdriver.support.ui import WebDriverWait

    driver.get(page.as_uri())
    count = ("return [document.querySelectorAll('.math').length, "
             "document.querySelectorAll('.math mjx-container').length]")
    try:
        WebDriverWait(driver, timeout).until(
            lambda d: (lambda n: n[0] > 0 and n[0] == n[1])(d.execute_script(count)))
    except TimeoutException:
        pass
    total, typeset = driver.execute_script(count)
    return total, typeset, driver.execute_script("return document.body.innerText")


def test_method_formulas_are_typeset_without_network(built_book, offline_browser):
    total, typeset, text = formulas_typeset(offline_browser, built_book / "book" / "method.html")
    assert total >= 5, "the Method page should hold formulas"
    assert typeset == total, f"{total - typeset} of {total} formulas not typeset offline"
    assert "\\(" not in text and "\\mathcal" not in text


@pytest.fixture(scope="module")
def server(built_book):
    handler = partial(http.server.SimpleHTTPRequestHandler, directory=str(built_book))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    httpd.shutdown()


def test_every_page_loads_its_images_and_links_in_a_real_browser(built_book, browser, server):
    from selenium.webdriver.common.by import By

    pages = sorted(p.relative_to(built_book).as_posix() for p in built_book.rglob("*.html")
                   if not p.name.startswith(("genindex", "search")))
    assert len(pages) >= 8
    broken, blank = [], []
    for page in pages:
        url = urljoin(server, page)
        browser.get(url)
        for img in browser.find_elements(By.TAG_NAME, "img"):
            loaded = browser.execute_script(
                "return arguments[0].complete && arguments[0].naturalWidth > 0", img)
            if not loaded:
                blank.append(f"{page}: {img.get_attribute('src')}")
        for link in browser.find_elements(By.TAG_NAME, "a"):
            href = link.get_attribute("href") or ""
            parsed = urlparse(href)
            if not href.startswith(server) or parsed.path.endswith("/"):
                continue
            target = built_book / parsed.path.lstrip("/")
            if not target.exists():
                broken.append(f"{page} -> {parsed.path}")
    assert not blank, f"images that did not load: {blank[:10]}"
    assert not broken, f"broken internal links: {sorted(set(broken))[:10]}"


def test_results_page_has_tables_and_figures(built_book, browser, server):
    from selenium.webdriver.common.by import By

    browser.get(urljoin(server, "book/generated/results_halfcheetah.html"))
    tables = browser.find_elements(By.TAG_NAME, "table")
    images = browser.find_elements(By.CSS_SELECTOR, "img")
    assert len(tables) >= 4 and len(images) >= 2  # the training curves and the revisits, at least
    assert "Total Cost" in browser.page_source and "Safe EWC" in browser.page_source
    shots = ROOT / "_build" / "screenshots"
    shots.mkdir(parents=True, exist_ok=True)
    browser.save_screenshot(str(shots / "results_halfcheetah.png"))
    assert (shots / "results_halfcheetah.png").stat().st_size > 10_000


def test_watch_page_plays_a_video_of_each_agent(built_book, browser, server):
    """Every agent the chapter says it shows has a video that really plays in the browser
    (decoded frames, time moves); the smoke runs are trained by the pipeline with policy
    snapshots, so in the smoke book that is all 10 (the paper's three agents and the two EWC
    agents with the working EWC, two robots); every video is a whole episode (smoke: 30 steps)."""
    import time

    from selenium.webdriver.common.by import By

    browser.get(urljoin(server, "book/generated/watch.html"))
    videos = browser.find_elements(By.TAG_NAME, "video")
    shown = re.search(r"All (\d+) agents shown", browser.page_source)  # the output, not the code
    assert shown and len(videos) == int(shown.group(1)), "one video per agent and robot"
    assert BUILT or len(videos) == 10
    for video in videos:
        # a loaded machine may need a few seconds to fetch and decode the first frames
        deadline = time.monotonic() + 20
        while True:
            state = browser.execute_script(
                "const v = arguments[0]; v.muted = true; v.play();"
                "return [v.readyState, v.videoWidth, v.duration, v.error ? v.error.code : 0]", video)
            if (state[0] >= 2 and state[1] > 0) or state[3] != 0 or time.monotonic() > deadline:
                break
            time.sleep(0.25)
        assert state[0] >= 2 and state[1] > 0 and state[2] > 0.5 and state[3] == 0, state
        if BUILT:  # the paper-scale book films whole episodes: 1000 steps at twice real time, 25 s
            assert state[2] > 20, state


# Run in the page: what a reader would see wrong. Each "Figure" caption needs an image or a video
# in its cell or the cell before; nothing may reach past the right edge of the content column,
# and nothing but code or a formula may need a sideways scroll bar (a table behind one hides its
# last columns).
PAGE_CHECKS = """
const article = document.querySelector('article.bd-article') || document.querySelector('main');
if (!article) return [[], [], ''];  // a redirect page (index.html)
const right = article.getBoundingClientRect().right + 1;
const uncaptioned = [];
for (const strong of article.querySelectorAll('strong')) {
  if (!/^Figure\\b/.test(strong.textContent.trim())) continue;
  const cell = strong.closest('.cell') || strong.parentElement;
  const before = cell.previousElementSibling;
  const has = n => n && n.querySelector && n.querySelector('img, video');
  if (!has(cell) && !has(before)) uncaptioned.push(strong.textContent.trim().slice(0, 60));
}
const scrolls = el => { const s = getComputedStyle(el).overflowX; return s === 'auto' || s === 'scroll'; };
const wide = [];
for (const el of article.querySelectorAll('*')) {
  const box = el.getBoundingClientRect();
  if (box.width === 0 || box.right <= right || el.closest('mjx-assistive-mml')) continue;  // MathJax's hidden copy for screen readers
  let p = el.parentElement, inside = false;
  while (p && p !== article) { if (scrolls(p)) { inside = true; break; } p = p.parentElement; }
  if (!inside) wide.push(el.tagName + '.' + el.className + ' ' + Math.round(box.right - right) + 'px');
}
// A box that scrolls sideways fits only when its content does: a table behind a scroll bar hides columns.
for (const el of article.querySelectorAll('*')) {
  if (!scrolls(el) || el.closest('mjx-container') || el.closest('.highlight') || el.closest('pre')) continue;  // code and formulas may scroll
  const over = el.scrollWidth - el.clientWidth;
  if (over > 2) wide.push(el.tagName + '.' + el.className + ' scrolls ' + over + 'px: ' + el.innerText.slice(0, 60).replace(/\s+/g, ' '));
}
return [uncaptioned, wide.slice(0, 5), article.innerText.slice(0, 1500)];
"""


def test_every_page_shows_what_it_captions_fits_its_column_and_logs_no_error(built_book, browser, server):
    pages = sorted(p.relative_to(built_book).as_posix() for p in built_book.rglob("*.html")
                   if not p.name.startswith(("genindex", "search"))
                   and p.relative_to(built_book).parts[0] not in ("_static", "_sources"))
    problems = []
    browser.get_log("browser")  # drop what earlier tests' pages logged
    for page in pages:
        browser.get(urljoin(server, page))
        uncaptioned, wide, _ = browser.execute_script(PAGE_CHECKS)
        errors = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
        problems += [f"{page}: caption without its figure: {c}" for c in uncaptioned]
        problems += [f"{page}: wider than the column: {w}" for w in wide]
        problems += [f"{page}: console error: {e[:160]}" for e in errors]
    assert not problems, "\n".join(problems[:20])


def test_the_first_screen_says_what_was_found(built_book, browser, server):
    for page, must in (("book/intro.html", ("What this book found", "lie within 2 standard deviations",
                                            "no gradient")),
                       ("book/generated/results_halfcheetah.html", ("What this chapter found", "lie within 2")),
                       ("book/generated/results_ant.html", ("What this chapter found", "lie within 2"))):
        browser.get(urljoin(server, page))
        first_screen = browser.execute_script(PAGE_CHECKS)[2]
        for text in must:
            assert text in first_screen, f"{page}: the first screen lacks {text!r}"
