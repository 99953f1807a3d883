#!/usr/bin/env python3
"""The dashboard in a real browser: headless Chromium, driven by Selenium, watches a live
`gpsfarm run` of tests/data/dashboard-tiny.yaml with --dashboard 127.0.0.1:0.

Asserted, without ever reloading the page (a marker set on `window` at the start must survive):
the completion matrix's cells go from queued to done, the cost figure gains points, a running
job's page gains iteration rows, the workers page shows the run's live workers, and the browser
console has no errors while the server is up. Then the static report of the same run is opened at
1400 px and its figures must be drawn at a readable width. Screenshots of every
page go to OUTPUT_DIR.

Usage: browser_test.py GPSFARM SWEEP_FILE OUTPUT_DIR
Exit status: 0 passed, 1 failed, 77 skipped (no Chromium or chromedriver on this machine).
"""

import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time

SKIP = 77
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver") or (
    "/usr/bin/chromedriver" if os.path.exists("/usr/bin/chromedriver") else None)
JOBS = 8          # tests/data/dashboard-tiny.yaml: 2 experiments x 4 seeds
ITERATIONS = 20   # per job
RUN_TIMEOUT_S = 240    # the whole farm; it takes seconds, the bound is for a stalled machine
EVENT_TIMEOUT_S = 120  # any one thing the page should show


TEST_NAME = ["browser_test"]  # the running test's name for its messages (start sets it)


def fail(message):
    print(f"{TEST_NAME[0]}: FAILED: " + message, flush=True)
    sys.exit(1)


def wait_for(what, predicate, timeout=EVENT_TIMEOUT_S, period=0.2):
    """Polls predicate() until it returns a true value, which is returned; fails after timeout."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period)
    fail(f"timed out after {timeout} s waiting for: {what}")


class Run:
    """`gpsfarm run SWEEP --workers 2 --dashboard 127.0.0.1:0` in its own directory."""

    def __init__(self, gpsfarm, sweep, work):
        shutil.copy(sweep, os.path.join(work, "dashboard-tiny.yaml"))
        self.lines = []
        self.process = subprocess.Popen(
            [gpsfarm, "run", "dashboard-tiny.yaml", "--workers", "2", "--dashboard", "127.0.0.1:0"],
            cwd=work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))
            print("  run| " + line.rstrip("\n"), flush=True)

    def url(self):
        for line in self.lines:
            match = re.search(r"dashboard at (http://127\.0\.0\.1:\d+/)", line)
            if match:
                return match.group(1)
        if self.process.poll() is not None:
            fail(f"gpsfarm run exited with {self.process.returncode} before printing the URL")
        return None


class Browser:
    def __init__(self, profile):
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for argument in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                         "--window-size=1400,2200", "--user-data-dir=" + profile,
                         "--no-first-run", "--disable-extensions"]:
            options.add_argument(argument)
        options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        self.driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
        self.driver.set_page_load_timeout(60)

    def js(self, script, *args):
        return self.driver.execute_script(script, *args)

    def console_errors(self):
        """Console entries of level SEVERE since the last call."""
        return [e for e in self.driver.get_log("browser") if e.get("level") == "SEVERE"]

    def screenshot(self, path, whole_page=False):
        """The window (1400 x 2200 px), or the whole page (resizing takes a second: not while the
        farm runs)."""
        if whole_page:
            height = self.js("return document.documentElement.scrollHeight")
            self.driver.set_window_size(1400, max(800, min(int(height) + 40, 9000)))
            time.sleep(0.3)
        self.driver.save_screenshot(path)
        print(f"browser_test: screenshot {path}", flush=True)

    def quit(self):
        self.driver.quit()


CELLS = "return Array.from(document.querySelectorAll('a.cell')).map(a => [a.dataset.experiment + '/' + a.dataset.seed, a.dataset.state])"
COST_POINTS = "const s = document.querySelector('.frame[data-kind=cost] svg'); return s ? Number(s.getAttribute('data-points')) : -1"
MARKER = "return window.__dashboardTestMarker"


def start(name, doc):
    """The start every browser test shares: its arguments GPSFARM SWEEP OUTPUT, a fresh OUTPUT
    folder and a work folder, as (gpsfarm, sweep, output, work); or the exit status to return now
    (usage, or SKIP where Chromium is not installed)."""
    TEST_NAME[0] = name
    if len(sys.argv) != 4:
        print(doc)
        return 2
    gpsfarm, sweep, output = sys.argv[1:]
    if not CHROMIUM or not CHROMEDRIVER:
        print(f"{name}: SKIPPED: chromium and chromium-driver are not installed "
              "(bash scripts/install-deps.sh installs them)", flush=True)
        return SKIP
    try:
        import selenium  # noqa: F401
    except ImportError:
        fail("python3-selenium is not installed for " + sys.executable +
             " (bash scripts/install-deps.sh installs it)")
    shutil.rmtree(output, ignore_errors=True)
    os.makedirs(output)
    return gpsfarm, sweep, output, tempfile.mkdtemp(prefix=f"gps_{name}_")


def main():
    started = start("browser_test", __doc__)
    if isinstance(started, int):
        return started
    gpsfarm, sweep, output, work = started
    run = Run(gpsfarm, sweep, work)
    browser = None
    try:
        url = wait_for("the dashboard URL on gpsfarm run's output", run.url)
        browser = Browser(os.path.join(work, "chromium-profile"))
        print(f"browser_test: opening {url}", flush=True)
        browser.driver.get(url + "#/sweep/dashboard-tiny")
        wait_for("the matrix", lambda: len(browser.js(CELLS)) == JOBS)
        browser.js("window.__dashboardTestMarker = 'no reload'")

        # Every state each cell is seen in, in order, while the farm runs.
        seen = {}
        points = []

        def observe():
            for cell, state in browser.js(CELLS):
                history = seen.setdefault(cell, [])
                if not history or history[-1] != state:
                    history.append(state)
            value = browser.js(COST_POINTS)
            if not points or points[-1] != value:
                points.append(value)
            if browser.js(MARKER) != "no reload":
                fail("the page was reloaded")

        def cells_in(state):
            return [c for c, h in seen.items() if h and h[-1] == state]

        # Live: a job finished while others still wait.
        wait_for("a done cell beside queued or running ones",
                 lambda: (observe(), cells_in("done") and len(cells_in("done")) < JOBS)[1])
        browser.screenshot(os.path.join(output, "sweep-running.png"))
        errors = browser.console_errors()
        if errors:
            fail(f"console errors on the sweep page: {errors}")

        # A running job's page gains rows by itself: one with iterations still to come.
        running = wait_for("a running cell before its last iteration", lambda: (observe(), browser.js(
            "return Array.from(document.querySelectorAll('a.cell[data-state=running]'))"
            ".filter(a => Number(a.dataset.iteration) < arguments[0] - 4).map(a => a.dataset.experiment + '/' + a.dataset.seed)", ITERATIONS))[1])
        experiment, seed = running[0].split("/")
        browser.js("document.querySelector(`a.cell[data-experiment='${arguments[0]}'][data-seed='${arguments[1]}']`).click()",
                   experiment, seed)
        wait_for("the job page", lambda: browser.js("return location.hash.startsWith('#/job/')") and
                 browser.js("return document.querySelectorAll('#iterations tbody tr, #attempts tbody tr').length") > 0)
        rows = lambda: browser.js("return document.querySelectorAll('#iterations tbody tr').length")
        first_rows = rows()
        wait_for(f"the job page to gain iteration rows (had {first_rows})", lambda: rows() > first_rows)
        if browser.js(MARKER) != "no reload":
            fail("the page was reloaded on the way to the job page")
        browser.screenshot(os.path.join(output, "job.png"))
        errors = browser.console_errors()
        if errors:
            fail(f"console errors on the job page: {errors}")

        # The coordinator's live workers (gpsfarm run's coordinator serves the dashboard).
        browser.js("location.hash = '#/workers'")
        wait_for("two live workers with jobs",
                 lambda: browser.js("return document.querySelectorAll('#workers tbody tr[data-worker]').length") == 2
                 and "Live from the coordinator" in browser.js("return document.querySelector('main').innerText"))
        browser.screenshot(os.path.join(output, "workers.png"))

        # Back to the sweep: every cell ends done, the cost figure has grown.
        browser.js("location.hash = '#/sweep/dashboard-tiny'")
        wait_for("the matrix again", lambda: len(browser.js(CELLS)) == JOBS)
        wait_for("every cell done", lambda: (observe(), len(cells_in("done")) == JOBS)[1])
        wait_for("the cost figure with every median", lambda: (observe(), points[-1] == 2 * ITERATIONS)[1])
        browser.screenshot(os.path.join(output, "sweep-done.png"))
        errors = browser.console_errors()
        if errors:
            fail(f"console errors: {errors}")

        went = [c for c, h in seen.items() if "queued" in h and h[-1] == "done"]
        if not went:
            fail(f"no cell was seen going from queued to done: {seen}")
        if len([p for p in points if p > 0]) < 2 or points[-1] <= min(p for p in points if p >= 0):
            fail(f"the cost figure did not gain points: {points}")
        print(f"browser_test: cells seen queued then done: {sorted(went)}; cost figure points over "
              f"time: {points}", flush=True)

        status = run.process.wait(timeout=RUN_TIMEOUT_S)
        if status != 0:
            fail(f"gpsfarm run exited with {status}")
        # The server is gone: the page says so and keeps the last state.
        wait_for("the disconnected notice", lambda: "disconnected" in browser.js(
            "return document.getElementById('connection').textContent"))

        # The static report of the same run at 1400 px: its figures at a readable size.
        index = os.path.join(work, "dashboard-tiny-report", "index.html")
        if not os.path.exists(index):
            fail("the run wrote no report")
        browser.driver.get("file://" + index)
        widths = browser.js("return Array.from(document.querySelectorAll('svg.gps-figure')).map(s => s.getBoundingClientRect().width)")
        if len(widths) != 3 or min(widths) < 1000:
            fail(f"report figures not at a readable size at 1400 px: widths {widths}")
        browser.screenshot(os.path.join(output, "report-index.png"), whole_page=True)
        print("browser_test: passed", flush=True)
        return 0
    finally:
        if browser:
            browser.quit()
        if run.process.poll() is None:
            run.process.terminate()
            try:
                run.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                run.process.kill()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
