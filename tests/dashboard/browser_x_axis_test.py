#!/usr/bin/env python3
"""The dashboard's x-axis selector in a real browser: headless Chromium, driven by Selenium, on
`gpsfarm dashboard` of a store that `gpsfarm run` has just filled with one MD-GPS and one BC job
(tests/data/dashboard-baselines-tiny.yaml, whose comment gives the budgets: MD-GPS's iteration i
at 28 + 6 i environment rollouts, BC's at 6 i).

Asserted on the rendered SVG of the sweep page's figures, read back through the axis' own tick
labels (so the numbers are what a reader of the picture sees):
  - x-axis "iteration": the axis title says so, MD-GPS's and BC's first points lie at 1;
  - switched to "environment rollouts per run": the cost figure's axis title says so, MD-GPS's
    points lie at 28 + 6 i (its first at 34: pre-training counted, not at 1), BC's at 6 i; the
    unstable figure's axis and bars too; the cost figure's CSV link gives the same rollouts;
  - switched back: the iteration axis again, without a reload.
A selector that changes nothing fails the first wait for the rollouts axis. Screenshots of both
axes go to OUTPUT_DIR.

Usage: browser_x_axis_test.py GPSFARM SWEEP_FILE OUTPUT_DIR
Exit status: 0 passed, 1 failed, 77 skipped (no Chromium or chromedriver on this machine).
"""

import csv
import io
import os
import shutil
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from browser_test import Browser, fail, start, wait_for  # noqa: E402

SWEEP = "baselines-tiny"
ITERATIONS = 4            # per job (the sweep file)
PER_ITERATION = 2 * 3     # M x N rollouts of every iteration of both algorithms
MD_BEFORE = 28            # MD-GPS's rollouts before iteration 1; BC flies none
RUN_TIMEOUT_S = 240       # the run takes seconds; the bound is for a stalled machine
TOLERANCE = 0.5           # in axis units: pixels are written to 0.1 px, some 0.05 rollouts here


def expected(experiment, iteration):
    return (MD_BEFORE if experiment == "MD" else 0) + PER_ITERATION * iteration


# What a reader sees in one figure of the page: the x-axis title (the text under the tick labels),
# the tick labels with their pixel positions, and each marker (cost) or bar (unstable) with its
# pixel centre and tooltip. Tick labels are the <text> elements 20 px above the axis title.
READ_FIGURE = """
const svg = document.querySelector(`.frame[data-kind=${arguments[0]}] svg`);
if (!svg) return null;
const texts = Array.from(svg.querySelectorAll(':scope > text'));
const title = texts.find(t => t.textContent === 'iteration' ||
                              t.textContent === 'environment rollouts per run');
if (!title) return {label: null};
const tickY = Number(title.getAttribute('y')) - 20;
const ticks = texts.filter(t => Math.abs(Number(t.getAttribute('y')) - tickY) < 0.05)
  .map(t => [Number(t.getAttribute('x')), Number(t.textContent)]);
const marks = Array.from(svg.querySelectorAll('circle, rect[fill-opacity="0.85"]'))
  .filter(m => m.querySelector('title'))
  .map(m => [m.tagName === 'circle' ? Number(m.getAttribute('cx'))
                                    : Number(m.getAttribute('x')) + Number(m.getAttribute('width')) / 2,
             m.querySelector('title').textContent]);
return {label: title.textContent, ticks, marks};
"""


def axis_values(figure):
    """{(experiment, iteration): x in axis units} of the figure's markers, through its ticks."""
    ticks = sorted(figure["ticks"])
    if len(ticks) < 2:
        fail(f"fewer than two x tick labels: {ticks}")
    (x0, v0), (x1, v1) = ticks[0], ticks[-1]
    if not x1 > x0 or not v1 > v0:
        fail(f"x ticks not increasing: {ticks}")
    values = {}
    for px, tooltip in figure["marks"]:
        # "MD, iteration 3 (1 seeds, 46 rollouts): ..." / "BC, iteration 2, 12 rollouts: ..."
        name, _, rest = tooltip.partition(", iteration ")
        iteration = int(rest.split()[0].rstrip(",:"))
        values[(name.split(" ")[0].split(":")[0], iteration)] = v0 + (px - x0) * (v1 - v0) / (x1 - x0)
    return values


def check_positions(what, values, position, tolerance=TOLERANCE):
    for experiment in ("MD", "BC"):
        for iteration in range(1, ITERATIONS + 1):
            key = (experiment, iteration)
            if key not in values:
                fail(f"{what}: no point of {experiment} iteration {iteration}: {sorted(values)}")
            want = position(experiment, iteration)
            if abs(values[key] - want) > tolerance:
                fail(f"{what}: {experiment} iteration {iteration} drawn at x = {values[key]:.2f}, "
                     f"expected {want}")


def main():
    started = start("browser_x_axis_test", __doc__)
    if isinstance(started, int):
        return started
    gpsfarm, sweep, output, work = started
    from selenium.webdriver.support.ui import Select
    dashboard = None
    browser = None
    try:
        # Real jobs, to the end: the store holds both complete runs.
        shutil.copy(sweep, os.path.join(work, "sweep.yaml"))
        run = subprocess.run([gpsfarm, "run", "sweep.yaml", "--workers", "2", "--db", "store.db",
                              "--out", "report"], cwd=work, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, timeout=RUN_TIMEOUT_S)
        for line in run.stdout.splitlines():
            print("  run| " + line, flush=True)
        if run.returncode != 0:
            fail(f"gpsfarm run exited with {run.returncode}")

        dashboard = subprocess.Popen([gpsfarm, "dashboard", "--db", "store.db", "--http",
                                      "127.0.0.1:0"], cwd=work, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True)
        url = dashboard.stdout.readline().strip()  # the URL alone on the first line
        if not url.startswith("http://127.0.0.1:"):
            fail(f"gpsfarm dashboard printed {url!r}, not its URL (exit {dashboard.poll()})")

        browser = Browser(os.path.join(work, "chromium-profile"))
        print(f"browser_x_axis_test: opening {url}", flush=True)
        browser.driver.get(url + "#/sweep/" + SWEEP)
        browser.js("window.__xAxisTestMarker = 'no reload'")

        def labelled(kind, label):
            """A predicate: the figure of `kind` as read, once its x-axis says `label` and it has
            points."""
            def read():
                f = browser.js(READ_FIGURE, kind)
                return f if f and f.get("label") == label and f["marks"] else None
            return read

        # The iteration axis first (the default): every point at its iteration.
        cost = wait_for("the cost figure on the iteration axis", labelled("cost", "iteration"))
        check_positions("iteration axis", axis_values(cost), lambda e, i: i)
        # Bars of one x side by side: within 0.4 of it on the iteration axis.
        unstable = wait_for("the unstable figure on the iteration axis",
                            labelled("unstable", "iteration"))
        check_positions("unstable, iteration axis", axis_values(unstable), lambda e, i: i)
        browser.screenshot(os.path.join(output, "x-axis-iteration.png"))

        # Rollouts: the selector redraws both figures on the rollouts spent.
        select = Select(browser.driver.find_element("id", "x-axis"))
        select.select_by_value("rollouts")
        cost = wait_for("the cost figure to be redrawn on the rollouts axis",
                        labelled("cost", "environment rollouts per run"))
        values = axis_values(cost)
        check_positions("rollouts axis", values, expected)
        print(f"browser_x_axis_test: rollouts axis, MD-GPS from {values[('MD', 1)]:.1f}, BC from "
              f"{values[('BC', 1)]:.1f}", flush=True)
        for _, tooltip in cost["marks"]:
            if tooltip.startswith("MD") and ", iteration 1 (" in tooltip:
                if f"{expected('MD', 1)} rollouts" not in tooltip:
                    fail(f"MD-GPS's first point's tooltip lacks its rollouts: {tooltip}")
        unstable = wait_for("the unstable figure on the rollouts axis",
                            labelled("unstable", "environment rollouts per run"))
        # Bars side by side within a rollout step of 6: each within 3 of its rollouts.
        check_positions("unstable, rollouts axis", axis_values(unstable), expected,
                        tolerance=PER_ITERATION / 2)
        # The figure's CSV link: the same rollouts, as numbers.
        href = browser.js("return document.querySelector('.frame[data-kind=cost]')"
                          ".parentElement.querySelector('.links a').href")
        text = browser.js("return fetch(arguments[0]).then(r => r.text())", href)
        rows = list(csv.DictReader(io.StringIO(text)))
        if not rows or "rollouts" not in rows[0]:
            fail(f"the cost figure's CSV ({href}) has no rollouts column: {text[:200]!r}")
        for row in rows:
            experiment = row["experiment"].split(" ")[0].split(":")[0]
            if float(row["rollouts"]) != expected(experiment, int(row["iteration"])):
                fail(f"CSV row {row}: rollouts should be {expected(experiment, int(row['iteration']))}")
        browser.screenshot(os.path.join(output, "x-axis-rollouts.png"))

        # And back.
        select.select_by_value("iteration")
        cost = wait_for("the cost figure back on the iteration axis", labelled("cost", "iteration"))
        check_positions("iteration axis again", axis_values(cost), lambda e, i: i)
        wait_for("the unstable figure back on the iteration axis", labelled("unstable", "iteration"))
        if browser.js("return window.__xAxisTestMarker") != "no reload":
            fail("the page was reloaded")
        errors = browser.console_errors()
        if errors:
            fail(f"console errors: {errors}")
        print("browser_x_axis_test: passed", flush=True)
        return 0
    finally:
        if browser:
            browser.quit()
        if dashboard and dashboard.poll() is None:
            dashboard.terminate()
            try:
                dashboard.wait(timeout=30)
            except subprocess.TimeoutExpired:
                dashboard.kill()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
