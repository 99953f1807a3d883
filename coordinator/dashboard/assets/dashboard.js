// gpsfarm dashboard: one page, views chosen by the address's #fragment, data from /api/
// (docs/dashboard.md). Live: every poll period the page asks /api/live whether the store (or the
// coordinator's state) changed, and only then the current view fetches its data again and
// changes only the cells, rows and figures whose content differs. No page reloads.
"use strict";

const app = {
  info: null,
  revisions: { store: -1, farm: -1 },
  view: null,        // the current view object
  route: "",
  failures: 0,
  pollTimer: 0,
  // Per sweep: which figure groups are open and the figure options, kept across views.
  figureState: new Map(),
};

// ---- small helpers -----------------------------------------------------------------------------

class HttpError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

async function fetchText(url) {
  const response = await fetch(url, { cache: "no-cache", credentials: "same-origin" });
  const text = await response.text();
  if (!response.ok) {
    let message = response.statusText;
    try { message = JSON.parse(text).error || message; } catch (e) { /* not JSON */ }
    throw new HttpError(response.status, message);
  }
  return text;
}

async function fetchJson(url) {
  return JSON.parse(await fetchText(url));
}

function query(params) {
  const parts = [];
  for (const [key, value] of Object.entries(params)) {
    if (value === undefined || value === null || value === "") continue;
    parts.push(encodeURIComponent(key) + "=" + encodeURIComponent(value));
  }
  return parts.length ? "?" + parts.join("&") : "";
}

// el("a", {href: "#/", class: "x"}, "text", child, ...): a DOM element; text is never parsed as
// HTML, so names from sweep files cannot inject markup.
function el(tag, attributes, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attributes || {})) {
    if (value === undefined || value === null || value === false) continue;
    if (key === "class") node.className = value;
    else if (key === "text") node.textContent = value;
    else if (key.startsWith("on")) node.addEventListener(key.slice(2), value);
    else node.setAttribute(key, value === true ? "" : value);
  }
  for (const child of children) {
    if (child === undefined || child === null || child === false) continue;
    node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return node;
}

// Changes a node only if its value differs (no redraw of what did not change).
function setText(node, text) {
  text = String(text);
  if (node.textContent !== text) node.textContent = text;
}
function setAttr(node, name, value) {
  value = String(value);
  if (node.getAttribute(name) !== value) node.setAttribute(name, value);
}

function num(x, digits = 3) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  if (x === 0) return "0";
  const abs = Math.abs(x);
  if (abs >= 1e5 || abs < 1e-3) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

function band(b) {
  if (!b || !b.count) return "–";
  return `${num(b.median)} [${num(b.lower)}, ${num(b.upper)}]`;
}

function duration(seconds) {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds) || seconds < 0) return "–";
  const s = Math.round(seconds);
  if (s < 60) return `${s}s`;
  const m = Math.floor(s / 60);
  if (m < 60) return `${m}m${String(s % 60).padStart(2, "0")}s`;
  const h = Math.floor(m / 60);
  return `${h}h${String(m % 60).padStart(2, "0")}m`;
}

function age(ms, now) {
  if (ms === null || ms === undefined) return "–";
  return duration(Math.max(0, (now - ms) / 1000)) + " ago";
}

// Local time as 2024-05-01 12:00:00 (unambiguous in every locale).
function time(ms) {
  if (ms === null || ms === undefined) return "–";
  const d = new Date(ms);
  const two = (n) => String(n).padStart(2, "0");
  return `${d.getFullYear()}-${two(d.getMonth() + 1)}-${two(d.getDate())} ` +
    `${two(d.getHours())}:${two(d.getMinutes())}:${two(d.getSeconds())}`;
}

function percent(part, whole) {
  return whole > 0 ? (100 * part / whole) : 0;
}

function banner(message, isError) {
  const node = document.getElementById("banner");
  if (!message) {
    node.hidden = true;
    return;
  }
  node.hidden = false;
  node.className = "banner" + (isError ? " error" : "");
  setText(node, message);
}

function connection(live) {
  const node = document.getElementById("connection");
  node.className = "connection " + (live ? "live" : "lost");
  setText(node, live ? "live" : "disconnected");
}

function stateBadge(state) {
  return el("span", { class: `badge state-${state}`, text: state });
}

// ---- views -------------------------------------------------------------------------------------

// Every view: constructor(params), async render(main) draws it, async refresh(what) updates it
// after the store ("store") or the coordinator ("farm") changed, tick(now) updates ages.

class SweepsView {
  constructor() { this.rows = new Map(); }

  async render(main) {
    document.title = "gpsfarm dashboard";
    main.replaceChildren(
      el("h1", { text: "Sweeps" }),
      el("p", { class: "note" }, "Every sweep in the store. Progress counts iterations of jobs " +
        "that are done, running or queued; the rate is over the last two minutes of stored " +
        "iterations."),
      this.table = el("table", { class: "data", id: "sweeps" },
        el("thead", {}, el("tr", {},
          ...["sweep", "progress", "done", "running", "queued", "failed", "iterations", "it/s",
              "ETA", "last iteration"].map((h, i) => el("th", { class: i >= 2 ? "num" : "", text: h })))),
        this.body = el("tbody")),
      this.empty = el("p", { class: "note", hidden: true, text: "The store holds no sweep yet." }));
    await this.refresh("store");
  }

  async refresh(what) {
    if (what !== "store") return;
    const data = await fetchJson("/api/sweeps");
    this.now = data.now_ms;
    this.empty.hidden = data.sweeps.length > 0;
    const seen = new Set();
    for (const s of data.sweeps) {
      seen.add(s.name);
      let row = this.rows.get(s.name);
      if (!row) {
        row = { tr: el("tr", { "data-sweep": s.name }) };
        row.link = el("a", { href: "#/sweep/" + encodeURIComponent(s.name), text: s.name });
        row.bar = el("div", { class: "bar" });
        row.cells = {};
        row.tr.append(el("td", {}, row.link), el("td", {}, row.bar));
        for (const key of ["done", "running", "queued", "failed", "iterations", "rate", "eta", "last"]) {
          row.cells[key] = el("td", { class: "num" });
          row.tr.append(row.cells[key]);
        }
        this.rows.set(s.name, row);
        this.body.append(row.tr);
      }
      const j = s.jobs;
      const parts = [["done", j.done], ["running", j.running], ["failed", j.failed], ["cancelled", j.cancelled]];
      if (row.bar.childElementCount === 0) {
        for (const [cls] of parts) row.bar.append(el("span", { class: cls }));
      }
      parts.forEach(([cls, n], i) => {
        row.bar.children[i].style.width = percent(n, j.total) + "%";
      });
      setAttr(row.bar, "title", `${j.done} done, ${j.running} running, ${j.queued} queued, ` +
        `${j.failed} failed, ${j.cancelled} cancelled of ${j.total} jobs`);
      setText(row.cells.done, `${j.done}/${j.total}`);
      setText(row.cells.running, j.running);
      setText(row.cells.queued, j.queued);
      setText(row.cells.failed, j.failed + (j.cancelled ? ` (+${j.cancelled} cancelled)` : ""));
      setText(row.cells.iterations, `${s.iterations.done}/${s.iterations.total}`);
      setText(row.cells.rate, s.iterations_per_second > 0 ? num(s.iterations_per_second) : "–");
      setText(row.cells.eta, s.eta_seconds === 0 ? "finished" : duration(s.eta_seconds));
      row.last = s.last_iteration_ms;
      setText(row.cells.last, age(s.last_iteration_ms, this.now));
    }
    for (const [name, row] of this.rows) {
      if (!seen.has(name)) { row.tr.remove(); this.rows.delete(name); }
    }
  }

  tick(now) {
    for (const row of this.rows.values()) setText(row.cells.last, age(row.last, now));
  }
}

class SweepView {
  constructor(name) {
    this.name = name;
    this.cells = new Map();     // "experiment\nseed" -> {a, key}
    this.figures = new Map();   // "group\nkind" -> {frame, csv, text, group}
    if (!app.figureState.has(name)) {
      app.figureState.set(name, { open: null, runs: "all", policy: false, iteration: null,
                                  x: "iteration" });
    }
    this.options = app.figureState.get(name);
  }

  async render(main) {
    const [sweep, matrix] = await Promise.all([
      fetchJson("/api/sweep" + query({ name: this.name })),
      fetchJson("/api/matrix" + query({ sweep: this.name })),
    ]);
    this.sweep = sweep;
    if (this.options.open === null) {
      // The first group open (all of them if there are few); the others load when opened.
      this.options.open = new Set(sweep.figures.slice(0, sweep.figures.length <= 3 ? 3 : 1).map((f) => f.name));
    }
    if (this.options.iteration === null) this.options.iteration = sweep.max_iterations || 1;
    document.title = `${sweep.name} · gpsfarm dashboard`;
    main.replaceChildren(...[
      el("h1", {}, "Sweep ", el("span", { id: "sweep-name", text: sweep.name })),
      this.summary = el("div", { class: "summary", id: "summary" }),
      sweep.loaded ? null : el("p", { class: "error-text" },
        "The stored sweep file does not load in this build, so iteration counts and figures are " +
        "unknown: " + sweep.load_error),
      el("h2", { text: "Jobs" }),
      el("div", { class: "legend" },
        ...["done", "running", "queued", "failed", "cancelled"].map((s) => stateBadge(s)),
        el("span", { class: "note", text: "Each cell is one (experiment, seed) job and links to it; a " +
          "running cell shows its last stored iteration, a failed one its reason on hover." })),
      this.matrixHolder = el("div", { class: "scroll" }),
      this.failures = el("ul", { class: "failures" }),
      el("h2", { text: "Figures" }),
      this.controls(),
      this.groups = el("div", { id: "groups" }),
      el("h2", { text: "Sweep file" }),
      el("details", {}, el("summary", { text: "as submitted" }),
        el("pre", { class: "sweep-file", text: sweep.text }))].filter((node) => node));
    this.drawMatrix(matrix);
    this.drawGroups();
    await Promise.all([this.refreshSummary(), this.refreshFigures()]);
  }

  controls() {
    const o = this.options;
    const running = el("input", { type: "checkbox", id: "include-running", checked: o.runs === "all" });
    running.addEventListener("change", () => {
      o.runs = running.checked ? "all" : "done";
      this.refreshFigures(true);
    });
    const policy = el("input", { type: "checkbox", id: "policy", checked: o.policy });
    policy.addEventListener("change", () => {
      o.policy = policy.checked;
      this.refreshFigures(true);
    });
    const xAxis = el("select", { id: "x-axis" },
      el("option", { value: "iteration", text: "iteration" }),
      el("option", { value: "rollouts", text: "environment rollouts per run" }));
    xAxis.value = o.x || "iteration";
    xAxis.addEventListener("change", () => {
      o.x = xAxis.value;
      this.refreshFigures(true);
    });
    const max = Math.max(1, this.sweep.max_iterations || 1);
    const slider = el("input", { type: "range", id: "distance-iteration", min: 1, max, step: 1,
                                 value: Math.min(o.iteration, max) });
    const shown = el("b", { text: slider.value });
    slider.addEventListener("input", () => setText(shown, slider.value));
    slider.addEventListener("change", () => {
      o.iteration = Number(slider.value);
      o.distanceChosen = true;
      this.refreshFigures(true, "distance");
    });
    const reset = el("button", { type: "button", text: "the group's iterations" });
    reset.addEventListener("click", () => {
      o.distanceChosen = false;
      this.refreshFigures(true, "distance");
    });
    return el("div", { class: "controls" },
      el("label", {}, running, " include running jobs (live; off = completed jobs only, exactly " +
        "the numbers of gpsfarm report)"),
      el("label", {}, policy, " global policy (cost and unstable figures of π_θ)"),
      el("label", {}, "x-axis of cost and unstable figures ", xAxis),
      el("span", {}, el("label", { for: "distance-iteration" }, "distance figures at iteration "),
        slider, " ", shown, " ", reset));
  }

  drawMatrix(matrix) {
    const table = el("table", { class: "matrix", id: "matrix" });
    table.append(el("thead", {}, el("tr", {}, el("th", { text: "experiment \\ seed" }),
      ...matrix.seeds.map((s) => el("th", { class: "seed", text: s })))));
    const body = el("tbody");
    const byKey = new Map(matrix.cells.map((c) => [c.experiment + "\n" + c.seed, c]));
    for (const e of matrix.experiments) {
      const tr = el("tr", {}, el("th", { title: e.label || "" }, e.name,
        e.paper ? el("span", { class: "paper", text: ` (${e.paper})` }) : null));
      for (const seed of matrix.seeds) {
        const cell = byKey.get(e.name + "\n" + seed);
        const td = el("td");
        if (cell) {
          const a = el("a", { class: "cell", "data-experiment": e.name, "data-seed": seed });
          td.append(a);
          this.cells.set(e.name + "\n" + seed, a);
          this.updateCell(a, cell);
        }
        tr.append(td);
      }
      body.append(tr);
    }
    table.append(body);
    this.matrixHolder.replaceChildren(table);
    this.layout = matrix.experiments.map((e) => e.name).join("\n") + "|" + matrix.seeds.join(",");
    this.drawFailures(matrix);
  }

  updateCell(a, c) {
    const label = {
      done: "✓ done",
      running: c.iterations ? `${c.iteration}/${c.iterations}` : `it. ${c.iteration}`,
      queued: "queued",
      failed: "✕ failed",
      cancelled: "cancelled",
    }[c.state] || c.state;
    setAttr(a, "href", "#/job/" + c.job_id);
    setAttr(a, "class", "cell state-" + c.state);
    setAttr(a, "data-state", c.state);
    setAttr(a, "data-iteration", c.iteration);
    setText(a, label);
    let title = `${c.experiment}, seed ${c.seed}: ${c.state}`;
    if (c.state === "running") title += ` on ${c.worker}, iteration ${c.iteration} of ${c.iterations || "?"} (attempt ${c.attempt})`;
    if (c.state === "done") title += ` (attempt ${c.attempt})`;
    if (c.error) title += "\n" + c.error;
    setAttr(a, "title", title);
  }

  drawFailures(matrix) {
    const failed = matrix.cells.filter((c) => c.state === "failed");
    const items = failed.map((c) => el("li", {},
      el("a", { href: "#/job/" + c.job_id, text: `${c.experiment}, seed ${c.seed}` }), ": " + c.error));
    this.failures.replaceChildren(...items);
  }

  async refreshSummary() {
    const data = await fetchJson("/api/sweeps");
    const s = data.sweeps.find((x) => x.name === this.name);
    if (!s) return;
    const j = s.jobs;
    const items = [
      ["jobs done", `${j.done}/${j.total}`], ["running", j.running], ["queued", j.queued],
      ["failed", j.failed + j.cancelled], ["iterations", `${s.iterations.done}/${s.iterations.total}`],
      ["it/s", s.iterations_per_second > 0 ? num(s.iterations_per_second) : "–"],
      ["ETA", s.eta_seconds === 0 ? "finished" : duration(s.eta_seconds)],
    ];
    if (this.summary.childElementCount !== items.length) {
      this.summary.replaceChildren(...items.map(([k]) => el("span", { class: "item" }, k + ": ",
        el("b", { "data-key": k }))));
    }
    items.forEach(([, v], i) => setText(this.summary.children[i].lastChild, v));
  }

  drawGroups() {
    const children = [];
    for (const group of this.sweep.figures) {
      const details = el("details", { class: "group", "data-group": group.name,
                                      open: this.options.open.has(group.name) });
      details.append(el("summary", { text: group.title }));
      for (const kind of group.kinds) {
        const heading = { cost: "Cost", unstable: "Unstable trajectories", distance: "Distance to the target" }[kind];
        const frame = el("div", { class: "frame empty", "data-kind": kind, text: "loading…" });
        const csv = el("a", { text: "CSV of this figure" });
        const svg = el("a", { text: "SVG", target: "_blank" });
        details.append(el("div", { class: "figure" }, el("h3", { text: heading }), frame,
          el("div", { class: "links" }, csv, " · ", svg)));
        this.figures.set(group.name + "\n" + kind, { frame, csv, svg, text: null, group, kind });
      }
      details.addEventListener("toggle", () => {
        if (details.open) this.options.open.add(group.name);
        else this.options.open.delete(group.name);
        if (details.open) this.refreshFigures();
      });
      children.push(details);
    }
    if (!children.length) children.push(el("p", { class: "note", text: "The sweep file has no figure groups." }));
    this.groups.replaceChildren(...children);
  }

  figureQuery(f) {
    const o = this.options;
    const params = { sweep: this.name, group: f.group.name, kind: f.kind, runs: o.runs };
    if (o.policy && f.kind !== "distance") params.policy = 1;
    if (o.x === "rollouts" && f.kind !== "distance") params.x = "rollouts";
    if (f.kind === "distance" && o.distanceChosen) params.iterations = o.iteration;
    return query(params);
  }

  // Fetches the figures of the open groups; a figure whose SVG did not change is left alone.
  async refreshFigures(force, onlyKind) {
    if (!this.sweep.loaded) return;
    const jobs = [];
    for (const f of this.figures.values()) {
      if (!this.options.open.has(f.group.name)) continue;
      if (onlyKind && f.kind !== onlyKind) continue;
      const q = this.figureQuery(f);
      setAttr(f.csv, "href", "/api/figure.csv" + q);
      setAttr(f.svg, "href", "/api/figure.svg" + q);
      jobs.push(fetchText("/api/figure.svg" + q).then((text) => {
        if (!force && text === f.text) return;
        f.text = text;
        const parsed = new DOMParser().parseFromString(text, "image/svg+xml");
        const svg = parsed.documentElement;
        if (svg.nodeName !== "svg") throw new Error("figure is not SVG");
        f.frame.classList.remove("empty");
        f.frame.replaceChildren(document.importNode(svg, true));
      }));
    }
    await Promise.all(jobs);
  }

  async refresh(what) {
    if (what !== "store") return;
    const matrix = await fetchJson("/api/matrix" + query({ sweep: this.name }));
    const layout = matrix.experiments.map((e) => e.name).join("\n") + "|" + matrix.seeds.join(",");
    if (layout !== this.layout) {
      this.cells.clear();
      this.drawMatrix(matrix);
    } else {
      for (const c of matrix.cells) {
        const a = this.cells.get(c.experiment + "\n" + c.seed);
        if (a) this.updateCell(a, c);
      }
      this.drawFailures(matrix);
    }
    await Promise.all([this.refreshSummary(), this.refreshFigures()]);
  }

  tick() {}
}

class JobView {
  constructor(id, attempt) {
    this.id = id;
    this.attempt = attempt;
    this.rows = new Map();  // iteration -> tr (stored iterations never change)
  }

  async render(main) {
    const job = await fetchJson("/api/job" + query({ id: this.id, attempt: this.attempt }));
    this.job = job;
    main.replaceChildren(
      el("p", {}, el("a", { href: "#/sweep/" + encodeURIComponent(job.sweep), text: "← sweep " + job.sweep })),
      el("h1", {}, `${job.experiment}, seed ${job.seed} `, this.badge = el("span")),
      this.facts = el("dl", { class: "facts" }),
      el("h2", { text: "Attempts" }),
      el("div", { class: "scroll" }, el("table", { class: "data", id: "attempts" },
        el("thead", {}, el("tr", {}, ...["attempt", "worker", "host", "version", "started", "ended",
          "duration", "outcome", "iterations", "error"].map((h) => el("th", { text: h })))),
        this.attemptsBody = el("tbody"))),
      this.iterationsTitle = el("h2"),
      el("p", { class: "note", text: "Costs: median [68.27 % band] over the iteration's " +
        "trajectories (samples: all M·N; π_θ: one noise-free rollout per condition). η, KL and ε: " +
        "mean over conditions (hover for each condition). Improvements: the step rule's predicted " +
        "and actual, mean over conditions." }),
      this.tableHolder = el("div", { class: "scroll" }));
    this.draw(job);
  }

  draw(job) {
    this.job = job;
    this.badge.replaceChildren(stateBadge(job.state));
    const facts = [
      ["job id", job.job_id], ["sweep", job.sweep], ["state", job.state],
      ["attempt", `${job.current_attempt} (${job.attempts_used} of ${job.max_attempts} used)`],
      ["worker", job.worker || "–"],
      ["iterations", `${job.last_iteration} of ${job.iterations_per_job || "?"}`],
      ["started", time(job.started_ms)], ["finished", time(job.finished_ms)],
    ];
    if (job.error) facts.push(["error", job.error]);
    this.facts.replaceChildren(...facts.flatMap(([k, v]) => [el("dt", { text: k }), el("dd", { text: v })]));
    this.attemptsBody.replaceChildren(...job.attempts.map((a) => el("tr",
      { class: a.attempt === job.shown_attempt ? "shown" : "" },
      el("td", {}, el("a", { href: `#/job/${job.job_id}/${a.attempt}`, text: a.attempt })),
      el("td", { text: a.worker }), el("td", { text: a.host || "–" }),
      el("td", { text: a.software_version || "–" }), el("td", { text: time(a.started_ms) }),
      el("td", { text: time(a.ended_ms) }),
      el("td", { class: "num", text: duration(((a.ended_ms || Date.now()) - a.started_ms) / 1000) }),
      el("td", { text: a.outcome }), el("td", { class: "num", text: a.iterations }),
      el("td", { text: a.error || "" }))));
    setText(this.iterationsTitle, `Iterations of attempt ${job.shown_attempt}` +
      (job.shown_attempt === job.current_attempt ? "" : " (not the current attempt)"));
    this.drawIterations(job.iterations);
  }

  drawIterations(iterations) {
    const phases = [];
    for (const it of iterations) {
      for (const [name] of it.phase_seconds) if (!phases.includes(name)) phases.push(name);
    }
    const layout = phases.join(",");
    if (!this.table || layout !== this.layout) {
      this.layout = layout;
      this.rows.clear();
      const heads = ["it.", "sampler / anchor", "sample cost", "unstable (samples · π_θ · held-out)",
        "π_θ cost (training)", "π_θ cost (held-out)", "step mult.", "η", "KL", "ε",
        "improvement predicted / actual", "C-step", "S-step loss", "π_θ variance (mean diag Σ_π)",
        ...phases.map((p) => p + " [s]"),
        "total [s]"];
      this.body = el("tbody");
      this.table = el("table", { class: "data", id: "iterations" },
        el("thead", {}, el("tr", {}, ...heads.map((h) => el("th", { text: h })))), this.body);
      this.tableHolder.replaceChildren(this.table);
    }
    for (const it of iterations) {
      if (this.rows.has(it.iteration)) continue;
      const tr = this.row(it, phases);
      this.rows.set(it.iteration, tr);
      this.body.append(tr);
    }
    if (!iterations.length) {
      this.tableHolder.replaceChildren(el("p", { class: "note", text: "No iteration stored yet." }));
      this.table = null;
    }
  }

  row(it, phases) {
    const mean = (key) => {
      const v = it.conditions.map((c) => c[key]).filter((x) => x !== null);
      return v.length ? v.reduce((a, b) => a + b, 0) / v.length : null;
    };
    const perCondition = (key) => it.conditions.map((c, i) => `condition ${i}: ${num(c[key], 4)}`).join("\n");
    const statuses = {};
    for (const c of it.conditions) statuses[c.c_step_status || "?"] = (statuses[c.c_step_status || "?"] || 0) + 1;
    const status = Object.entries(statuses).map(([k, n]) => `${n}× ${k}`).join(", ");
    const seconds = new Map(it.phase_seconds);
    return el("tr", { "data-iteration": it.iteration },
      el("td", { class: "num", text: it.iteration }),
      el("td", { text: `${it.sampler} / ${it.anchor}` + (it.demonstration_cost ? " (demo cost)" : "") }),
      el("td", { text: band(it.sample_cost) }),
      el("td", { class: "num", text: `${it.sample_unstable}/${it.sample_count} · ` +
        `${it.policy_unstable}/${it.policy_count} · ` +
        (it.test_unstable === null ? "–" : `${it.test_unstable}/${it.test_count}`) }),
      el("td", { text: band(it.policy_cost) }),
      el("td", { text: band(it.test_cost) }),
      el("td", { class: "num", text: num(it.step_mult) }),
      el("td", { class: "num", title: perCondition("eta"), text: num(mean("eta")) }),
      el("td", { class: "num", title: perCondition("kl"), text: num(mean("kl")) }),
      el("td", { class: "num", title: perCondition("epsilon"), text: num(mean("epsilon")) }),
      el("td", { class: "num", text: `${num(it.predicted_improvement)} / ${num(it.actual_improvement)}` }),
      el("td", { text: status || "–" }),
      el("td", { class: "num", text: (it.s_step ? `${num(it.s_step_loss_before)} → ${num(it.s_step_loss_after)}` : "–") +
        (it.catch_up_s_step ? " (catch-up)" : "") }),
      el("td", { class: "num", title: it.policy_variance.map((v, j) => `u${j}: ${num(v, 4)}`).join("\n"),
        text: it.policy_variance_mean === null ? "–" : num(it.policy_variance_mean, 4) }),
      ...phases.map((p) => el("td", { class: "num", text: seconds.has(p) ? num(seconds.get(p)) : "–" })),
      el("td", { class: "num", text: num(it.seconds) }));
  }

  async refresh(what) {
    if (what !== "store") return;
    const job = await fetchJson("/api/job" + query({ id: this.id, attempt: this.attempt }));
    this.draw(job);
  }

  tick() {}
}

class WorkersView {
  async render(main) {
    main.replaceChildren(
      el("h1", { text: "Workers" }),
      this.source = el("p", { class: "note" }),
      el("h2", { text: "Workers" }),
      el("div", { class: "scroll" }, el("table", { class: "data", id: "workers" },
        el("thead", {}, this.workerHead = el("tr")), this.workersBody = el("tbody"))),
      el("h2", { text: "Leases (running attempts)" }),
      el("div", { class: "scroll" }, el("table", { class: "data", id: "leases" },
        el("thead", {}, el("tr", {}, ...["job", "sweep", "experiment", "seed", "attempt", "worker",
          "iteration", "lease expires"].map((h) => el("th", { text: h })))),
        this.leasesBody = el("tbody"))));
    await this.refresh("store");
  }

  async refresh() {
    const data = await fetchJson("/api/workers");
    this.data = data;
    const live = data.source === "coordinator";
    setText(this.source, live
      ? `Live from the coordinator (${data.endpoint}): ${data.workers.length} connected workers, ` +
        `${data.running} running and ${data.queued} queued jobs, ${num(data.iterations_per_second)} ` +
        `iterations/s; leases of ${data.lease_ms / 1000} s are renewed by every heartbeat.`
      : "From the store: every worker that ever connected, with its last contact as stored, and " +
        "the running jobs with the lease written at their grant. Serve the dashboard from the " +
        "coordinator (gpsfarm coordinator --http) for live heartbeats and leases.");
    const heads = ["name", "host", "slots", "version", live ? "last heartbeat" : "last seen",
      live ? "draining" : "first seen", "jobs held"];
    if (this.workerHead.childElementCount !== heads.length || this.workerHead.textContent !== heads.join("")) {
      this.workerHead.replaceChildren(...heads.map((h) => el("th", { text: h })));
    }
    this.workersBody.replaceChildren(...data.workers.map((w) => el("tr", { "data-worker": w.name },
      el("td", { text: w.name }), el("td", { text: w.host }), el("td", { class: "num", text: w.slots }),
      el("td", { text: w.software_version || "–" }),
      el("td", { class: "age", "data-ms": w.last_seen_ms, text: age(w.last_seen_ms, data.now_ms) }),
      el("td", { text: live ? (w.draining ? "yes" : "no") : time(w.first_seen_ms) }),
      el("td", {}, ...w.jobs.flatMap((id, i) => [i ? ", " : "", el("a", { href: "#/job/" + id, text: id.slice(0, 12) })])))));
    this.leasesBody.replaceChildren(...data.leases.map((l) => el("tr", {},
      el("td", {}, el("a", { href: "#/job/" + l.job_id, text: l.job_id.slice(0, 12) })),
      el("td", { text: l.sweep }), el("td", { text: l.experiment }),
      el("td", { class: "num", text: l.seed === null ? "–" : l.seed }),
      el("td", { class: "num", text: l.attempt }), el("td", { text: l.worker }),
      el("td", { class: "num", text: l.iteration }),
      el("td", { class: "lease", "data-ms": l.lease_deadline_ms,
                 text: l.lease_deadline_ms === null ? "–" : "in " + duration((l.lease_deadline_ms - data.now_ms) / 1000) }))));
    if (!data.workers.length) {
      this.workersBody.append(el("tr", {}, el("td", { colspan: heads.length, class: "note", text: "no workers" })));
    }
    if (!data.leases.length) {
      this.leasesBody.append(el("tr", {}, el("td", { colspan: 8, class: "note", text: "no running attempts" })));
    }
  }

  tick(now) {
    if (!this.data) return;
    for (const td of this.workersBody.querySelectorAll("td.age")) {
      setText(td, age(Number(td.dataset.ms), now));
    }
  }
}

// ---- routing and the live loop -----------------------------------------------------------------

function parseRoute(hash) {
  const parts = hash.replace(/^#\/?/, "").split("/").map((p) => decodeURIComponent(p));
  if (parts[0] === "sweep" && parts[1]) return { view: () => new SweepView(parts[1]), nav: "sweeps" };
  if (parts[0] === "job" && parts[1]) {
    return { view: () => new JobView(parts[1], parts[2] ? Number(parts[2]) : undefined), nav: "sweeps" };
  }
  if (parts[0] === "workers") return { view: () => new WorkersView(), nav: "workers" };
  return { view: () => new SweepsView(), nav: "sweeps" };
}

async function show() {
  const route = parseRoute(location.hash);
  app.route = location.hash;
  for (const id of ["sweeps", "workers"]) {
    document.getElementById("nav-" + id).classList.toggle("active", route.nav === id);
  }
  const view = route.view();
  app.view = view;
  const main = document.getElementById("view");
  try {
    await view.render(main);
    if (app.view === view) banner(null);
  } catch (error) {
    if (app.view !== view) return;
    main.replaceChildren(el("h1", { text: "Cannot show this page" }),
      el("p", { class: "error-text", text: error.message }),
      el("p", {}, el("a", { href: "#/", text: "back to the sweeps" })));
  }
}

async function poll() {
  try {
    const live = await fetchJson("/api/live");
    if (app.failures > 0) banner(null);
    app.failures = 0;
    connection(true);
    const storeChanged = live.store_revision !== app.revisions.store;
    const farmChanged = live.farm_revision !== app.revisions.farm;
    app.revisions = { store: live.store_revision, farm: live.farm_revision };
    const view = app.view;
    if (view) {
      try {
        if (storeChanged) await view.refresh("store");
        else if (farmChanged) await view.refresh("farm");
      } catch (error) {
        if (app.view === view) banner("Could not update this page: " + error.message, true);
      }
    }
    if (view && view.tick) view.tick(live.now_ms);
  } catch (error) {
    app.failures += 1;
    connection(false);
    banner(error.status === 401
      ? "The dashboard needs its token: open the address with ?token=… (docs/dashboard.md)."
      : "Lost the connection to the dashboard server (the run may have ended); the page shows " +
        "the last state and reconnects when the server is back.", true);
  }
  // Slower while the server is away.
  const period = app.info ? app.info.poll_ms : 1000;
  app.pollTimer = setTimeout(poll, app.failures ? Math.min(10000, period * (1 + app.failures)) : period);
}

async function start() {
  try {
    app.info = await fetchJson("/api/info");
    setText(document.getElementById("store"),
      `${app.info.store} (read-only, ${app.info.source === "coordinator" ? "live from the coordinator" : "store"}) · gpsfarm ${app.info.version}`);
  } catch (error) {
    connection(false);
    banner("Cannot reach the dashboard's API: " + error.message, true);
  }
  try {
    // The revisions the first drawing reflects, so the first poll sees only later changes.
    const live = await fetchJson("/api/live");
    app.revisions = { store: live.store_revision, farm: live.farm_revision };
  } catch (error) { /* poll() reports it */ }
  window.addEventListener("hashchange", show);
  await show();
  poll();
}

start();
