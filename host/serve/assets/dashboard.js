// The MoMaStage dashboard: a client of the host's HTTP API. A live run
// (its Server-Sent-Events stream) and a run replayed from the run log go
// through the same `apply`, so both render the same way.
"use strict";

const $ = (id) => document.getElementById(id);

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null) continue;
    if (k === "class") e.className = v;
    else if (k.startsWith("data-")) e.setAttribute(k, v);
    else e[k] = v;
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function svg(tag, attrs, ...children) {
  const e = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

// ---- Talking to the server ---------------------------------------------

/// The bearer token, when the server was bound beyond loopback and asked
/// for one: typed into the header's form, kept for this tab only.
const auth = { token: sessionStorage.getItem("momastage-token") || "" };

function headers(extra) {
  const h = { ...(extra || {}) };
  if (auth.token) h.authorization = `Bearer ${auth.token}`;
  return h;
}

/// The server refused us for want of the right token: ask for it.
function askForToken(why) {
  $("token-form").hidden = false;
  $("token-why").textContent = why;
  $("token").focus();
}

async function authorised(path, init) {
  const r = await fetch(path, { ...init, headers: headers(init && init.headers) });
  if (r.status === 401) askForToken(auth.token ? "the token was refused" : "this server needs an access token");
  return r;
}

async function api(method, path, body) {
  const init = { method, headers: {} };
  if (body !== undefined) {
    init.headers["content-type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const r = await authorised(path, init);
  const text = await r.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = text; }
  if (!r.ok) {
    const why = data && data.error ? data.error : `${r.status} ${text}`;
    const err = new Error(why);
    err.field = data && data.field;
    throw err;
  }
  return data;
}

function notice(text) {
  const n = $("notice");
  n.textContent = text;
  n.hidden = !text;
}

// ---- The skill graph ---------------------------------------------------

const graph = { nodes: new Map(), successors: new Map(), current: null, moves: 0 };

/// A node's column: action skills apart, semantic skills by what they do
/// (the verb after an arm prefix: navigate, pick, place, open, …).
function columnOf(node) {
  if (node.kind === "action") return "action skills";
  const id = node.id.replace(/^(left|right|both)-arms?-/, "");
  return id.split("-")[0];
}

function drawGraph(doc) {
  const nodes = doc.nodes || [];
  const columns = new Map();
  for (const n of nodes) {
    const c = columnOf(n);
    if (!columns.has(c)) columns.set(c, []);
    columns.get(c).push(n);
  }
  const order = [...columns.keys()].sort((a, b) => {
    const rank = (k) => (k === "navigate" ? 0 : k === "action skills" ? 2 : 1);
    return rank(a) - rank(b) || a.localeCompare(b);
  });
  const width = (n) => Math.max(120, n.id.length * 6.2 + 12);
  const colWidth = order.map((c) => Math.max(...columns.get(c).map(width)));
  const rowH = 22, top = 24, gap = 28;
  const root = svg("svg", { id: "graph-svg", role: "img" });
  const edges = svg("g", { id: "graph-edges" });
  root.append(edges);
  let x = 8, height = 0;
  order.forEach((c, ci) => {
    root.append(svg("text", { x, y: 14, class: "col-title" }, c));
    columns.get(c).sort((a, b) => a.id.localeCompare(b.id)).forEach((n, i) => {
      const y = top + i * rowH;
      const g = svg("g", { class: `node ${n.kind}`, "data-node": n.id, transform: `translate(${x},${y})` },
        svg("rect", { width: colWidth[ci], height: rowH - 4, rx: 3 }),
        svg("text", { x: 6, y: 13 }, n.id),
        svg("title", {}, `${n.id}\n${n.description || ""}`));
      root.append(g);
      graph.nodes.set(n.id, { g, x, y, w: colWidth[ci] });
      height = Math.max(height, y + rowH);
    });
    x += colWidth[ci] + gap;
  });
  for (const e of doc.edges || []) {
    if (!graph.successors.has(e.from)) graph.successors.set(e.from, []);
    graph.successors.get(e.from).push(e.to);
  }
  root.setAttribute("width", x);
  root.setAttribute("height", height + 8);
  $("graph").replaceChildren(root);
  $("graph-info").textContent = `${nodes.length} skills, ${(doc.edges || []).length} edges`;
}

/// Mark `node` as the step under way, with its edges to what may follow.
function highlight(node) {
  const host = $("graph");
  if (graph.current === node) return;
  if (graph.current && graph.nodes.has(graph.current)) {
    graph.nodes.get(graph.current).g.classList.remove("current");
  }
  const edges = $("graph-edges");
  if (edges) edges.replaceChildren();
  graph.current = node;
  if (node) {
    graph.moves += 1;
    const at = graph.nodes.get(node);
    if (at) {
      at.g.classList.add("current");
      for (const next of graph.successors.get(node) || []) {
        const to = graph.nodes.get(next);
        if (!to) continue;
        const [x1, y1] = [at.x + at.w, at.y + 9];
        const [x2, y2] = [to.x, to.y + 9];
        edges.append(svg("path", {
          class: "edge next",
          d: `M${x1},${y1} C${x1 + 40},${y1} ${x2 - 40},${y2} ${x2},${y2}`,
        }));
      }
      // Keep the step in sight inside the graph's box, not the page.
      host.scrollLeft = Math.max(0, at.x + at.w / 2 - host.clientWidth / 2);
      host.scrollTop = Math.max(0, at.y - host.clientHeight / 2);
    }
  }
  host.dataset.current = node || "";
  host.dataset.moves = String(graph.moves);
}

function markNodes(cls, ids) {
  for (const { g } of graph.nodes.values()) g.classList.remove(cls);
  for (const id of ids) {
    const n = graph.nodes.get(id);
    if (n) n.g.classList.add(cls);
  }
}

// ---- A run's view ------------------------------------------------------

const view = {
  source: null,   // the event stream of a live run
  run: null,      // what is shown: { live, id, title }
  plan: [],
  done: [],
};

function resetView(title, live) {
  if (view.source) view.source.close();
  view.source = null;
  view.run = { live, title };
  view.plan = [];
  view.done = [];
  graph.moves = 0;
  highlight(null);
  markNodes("planned", []);
  markNodes("done", []);
  for (const id of ["plan", "trace", "steps", "incidents"]) $(id).replaceChildren();
  $("plan-verdict").textContent = "";
  $("state").replaceChildren(el("span", { class: "muted" }, "no state yet"));
  $("telemetry").replaceChildren(el("span", { class: "muted" }, "no telemetry in this stream"));
  $("frames").replaceChildren(el("span", { class: "muted" }, "no camera frames in this stream"));
  $("run-title").textContent = title;
  setStatus(live ? "starting" : "replaying");
}

function setStatus(status) {
  const s = $("run-status");
  s.textContent = status;
  s.dataset.status = status;
}

function occupancy(o) {
  if (o === "free" || o === null || o === undefined) return "free";
  if (typeof o === "object" && "holding" in o) return `holding ${o.holding}`;
  return JSON.stringify(o);
}

function stateList(state) {
  if (!state || typeof state !== "object") return el("span", { class: "muted" }, "unknown");
  const dl = el("dl");
  dl.append(el("dt", {}, "region"), el("dd", { "data-field": "region" }, state.region || "none"));
  for (const g of state.grippers || []) {
    dl.append(el("dt", {}, g.gripper), el("dd", { "data-gripper": g.gripper }, occupancy(g.occupancy)));
  }
  const flags = Object.entries(state.flags || {}).filter(([, v]) => v).map(([k]) => k);
  if (flags.length) dl.append(el("dt", {}, "flags"), el("dd", {}, flags.join(", ")));
  const placed = Object.entries(state.placements || {}).map(([o, r]) => `${o}@${r}`);
  if (placed.length) dl.append(el("dt", {}, "placements"), el("dd", {}, placed.join(", ")));
  return dl;
}

function showState(state) {
  $("state").replaceChildren(stateList(state));
}

function showPlan(steps, trace, verdict) {
  view.plan = steps || [];
  $("plan").replaceChildren(...view.plan.map((s, i) =>
    el("li", { "data-node": s, "data-position": i + 1, class: i < view.done.length ? "done" : "" }, s)));
  markNodes("planned", view.plan);
  if (verdict !== undefined) $("plan-verdict").textContent = verdict;
  if (trace) {
    $("trace").replaceChildren(...trace.map((st) => {
      const li = el("li");
      const held = (st.grippers || []).map((g) => `${g.gripper}: ${occupancy(g.occupancy)}`).join("; ");
      li.textContent = `${st.region || "?"} | ${held}`;
      return li;
    }));
  }
}

function markPlanPosition(position) {
  const items = $("plan").children;
  for (let i = 0; i < items.length; i += 1) {
    items[i].classList.toggle("current", i + 1 === position);
    items[i].classList.toggle("done", i + 1 < position);
  }
}

function incident(kind, text) {
  $("incidents").append(el("li", { class: kind, "data-kind": kind }, text));
}

function outcomeText(outcome) {
  if (!outcome) return "?";
  if (outcome.failure === null || outcome.failure === undefined) return "ok";
  return `${outcome.failure}${outcome.message ? `: ${outcome.message}` : ""}`;
}

function stepStarted(e) {
  highlight(e.node);
  markPlanPosition(e.position);
  if (view.plan.length === 0 && e.total) {
    // A replay of a log without the plan event: the plan grows as it runs.
    $("plan-verdict").textContent = `${e.total} steps`;
  }
  const args = (e.args || []).map(([k, v]) => `${k}=${v}`).join(" ");
  $("steps").append(el("li", { class: "step", "data-index": e.index, "data-node": e.node, "data-outcome": "running" },
    `${e.node}${args ? ` (${args})` : ""}`, el("span", { class: "outcome" }, "running")));
}

function stepFinished(e) {
  const li = $("steps").querySelector(`li[data-index="${e.index}"]`);
  const mismatched = (e.mismatches || []).length > 0;
  const outcome = mismatched ? "mismatch" : outcomeText(e.outcome);
  if (li) {
    li.dataset.outcome = outcome === "ok" ? "ok" : mismatched ? "mismatch" : "failed";
    li.querySelector(".outcome").textContent = mismatched ? `${outcome}: ${e.mismatches.join("; ")}` : outcome;
  }
  if (!mismatched) {
    view.done.push(e.node);
    markNodes("done", view.done);
  }
  showState(e.observed);
}

function telemetry(t) {
  const rows = [];
  for (const a of t.arms || []) {
    const r = a.reading || {};
    rows.push(el("tr", {}, el("th", {}, `arm ${a.arm}`),
      el("td", {}, r.status === "ok" ? r.positions.map((p) => p.toFixed(2)).join(" ") : `failed: ${r.error}`),
      el("td", {}, age(r))));
  }
  for (const g of t.grippers || []) {
    const r = g.reading || {};
    rows.push(el("tr", {}, el("th", {}, `gripper ${g.gripper}`),
      el("td", {}, r.status === "ok" ? `width ${(r.width * 1000).toFixed(1)} mm, effort ${r.effort.toFixed(2)}` : `failed: ${r.error}`),
      el("td", {}, age(r))));
  }
  const b = t.base || {};
  rows.push(el("tr", {}, el("th", {}, "base"),
    el("td", {}, b.status === "ok"
      ? `x ${b.x.toFixed(2)} y ${b.y.toFixed(2)} θ ${b.theta.toFixed(2)} v ${b.linear.toFixed(2)} ω ${b.angular.toFixed(2)}`
      : `failed: ${b.error}`),
    el("td", {}, age(b))));
  $("telemetry").replaceChildren(
    el("p", { class: "muted" }, `step ${t.index}, ${t.point}`),
    el("table", { id: "telemetry-table" },
      el("tr", {}, el("th", {}, "device"), el("th", {}, "reading"), el("th", {}, "age")), ...rows));
}

function age(r) {
  return r && typeof r.age_ms === "number" ? `${r.age_ms.toFixed(0)} ms` : "—";
}

function frame(f) {
  const box = $("frames");
  if (!box.querySelector("figure")) box.replaceChildren();
  const types = { png: "image/png", jpeg: "image/jpeg" };
  let fig = box.querySelector(`figure[data-camera="${CSS.escape(f.camera)}"]`);
  if (!fig) {
    fig = el("figure", { "data-camera": f.camera }, el("img", { alt: f.camera }), el("figcaption"));
    box.append(fig);
  }
  const cap = `${f.camera}, ${f.width}×${f.height}, after step ${f.index}`;
  if (types[f.encoding] && f.data) {
    fig.querySelector("img").src = `data:${types[f.encoding]};base64,${f.data}`;
    fig.querySelector("figcaption").textContent = cap;
  } else {
    fig.querySelector("figcaption").textContent = `${cap} (${f.encoding}: not shown)`;
  }
}

function ended(e) {
  highlight(null);
  setStatus(e.status || "ended");
  if (e.error) notice(`the run ended in error: ${e.error}`);
  const r = e.report;
  if (r) {
    incident("end", `ended ${e.status}: ${r.completed.length} of ${r.executed.length} steps completed, ` +
      `${r.deviations} deviations, ${r.replans} replans, ${r.semantic_checks} checks` +
      (r.terminal ? `, terminal cause ${r.terminal}` : ""));
    if (r.final_state) showState(r.final_state);
  }
  refreshHistory();
}

/// One event of a run, live or replayed.
function apply(kind, e) {
  switch (kind) {
    case "initial-state": showState(e); break;
    case "plan":
      showPlan(e.plan, e.trace, e.plan ? (e.verified ? "verified" : "not verified") : "no plan");
      for (const a of e.attempts || []) {
        if (a.verdict && !a.verdict.startsWith("accepted")) incident("rejected", `proposal rejected: ${a.verdict}`);
      }
      setStatus(e.plan ? "executing" : "no-plan");
      break;
    case "step-started": setStatus(view.run.live ? "executing" : "replaying"); stepStarted(e); break;
    case "step-finished": stepFinished(e); break;
    case "state": showState(e.state); break;
    case "semantic-check":
      incident(e.holds ? "check-ok" : "check-failed",
        `step ${e.index} ${e.node}: scene check ${e.holds ? "holds" : "does not hold"}: ${e.explanation}`);
      break;
    case "unconfirmed": incident("unconfirmed", `step ${e.index} ${e.node}: unconfirmed: ${e.reason}`); break;
    case "deviation":
      incident("deviation", `step ${e.index} ${e.node}: deviation${e.failure ? ` (${e.failure})` : ""}: ` +
        `${(e.mismatches || []).join("; ") || "outcome not reached"}`);
      break;
    case "retry": incident("retry", `step ${e.index}: retry: ${e.reason}`); break;
    case "replanned":
      incident("replanned", `after step ${e.index}: replanned: ${e.plan.join(" → ")}`);
      showPlan([...(e.prefix || []), ...(e.plan || [])]);
      break;
    case "reloaded": incident("reloaded", `plugins reloaded: ${(e.files || []).join(", ")}`); break;
    case "adapter-reloaded": incident("reloaded", `adapter reloaded: ${e.plugin} ${e.version}`); break;
    case "reload-rejected": incident("rejected", `reload refused: ${e.reason}`); break;
    case "telemetry": telemetry(e); break;
    case "frame": frame(e); break;
    case "finished": if (!view.run.live) ended({ status: e.end && e.end.end }); break;
    case "end": ended(e); break;
    case "lagged": notice(`this page fell behind the run by ${e.missed} events; reload the run from history`); break;
    default: break;
  }
}

const STREAMED = ["initial-state", "plan", "step-started", "step-finished", "state", "semantic-check",
  "unconfirmed", "deviation", "retry", "replanned", "reloaded", "adapter-reloaded", "reload-rejected",
  "telemetry", "frame", "finished", "end", "lagged"];

/// A Server-Sent Events stream read with `fetch`, so that it carries the
/// token (an `EventSource` cannot set headers). `onEvent(kind, data)` for
/// each event; `close()` ends it.
function eventStream(path, onEvent, onClosed) {
  const abort = new AbortController();
  const stream = { closed: false, close() { stream.closed = true; abort.abort(); } };
  (async () => {
    try {
      const r = await authorised(path, { signal: abort.signal, headers: { accept: "text/event-stream" } });
      if (!r.ok) throw new Error(`${r.status} ${await r.text()}`);
      const reader = r.body.getReader();
      const decoder = new TextDecoder();
      let buffer = "";
      let kind = "message";
      let data = [];
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buffer += decoder.decode(value, { stream: true });
        let nl;
        while ((nl = buffer.indexOf("\n")) >= 0) {
          const line = buffer.slice(0, nl).replace(/\r$/, "");
          buffer = buffer.slice(nl + 1);
          if (line === "") {
            if (data.length) onEvent(kind, data.join("\n"));
            kind = "message";
            data = [];
          } else if (line.startsWith(":")) {
            // a keep-alive comment
          } else {
            const colon = line.indexOf(":");
            const field = colon < 0 ? line : line.slice(0, colon);
            const v = colon < 0 ? "" : line.slice(colon + 1).replace(/^ /, "");
            if (field === "event") kind = v;
            else if (field === "data") data.push(v);
          }
          if (stream.closed) return;
        }
      }
      if (!stream.closed) onClosed("the run's event stream closed");
    } catch (err) {
      if (!stream.closed) onClosed(`the run's event stream failed: ${err.message}`);
    }
  })();
  return stream;
}

function follow(run) {
  resetView(`run ${run.id}: ${run.task || run.instruction} (${run.method}, seed ${run.seed})`, true);
  $("run-title").dataset.run = run.id;
  const source = eventStream(`/runs/${run.id}/events`, (kind, text) => {
    if (!STREAMED.includes(kind)) return;
    let data = null;
    try { data = JSON.parse(text); } catch (_) { data = {}; }
    apply(kind, data);
    if (kind === "end" || kind === "lagged") source.close();
  }, notice);
  view.source = source;
}

async function replay(id) {
  notice("");
  try {
    const rec = await api("GET", `/history/${id}`);
    const r = rec.run;
    resetView(`replay of logged run ${r.id}: ${r.task || r.instruction} (${r.method}, seed ${r.seed ?? "—"})`, false);
    const initial = rec.snapshots.find((s) => s.label.startsWith("initial"));
    if (initial) apply("initial-state", initial.state);
    for (const ev of rec.events) apply(ev.kind, ev.data);
    setStatus(r.status);
  } catch (err) {
    notice(`cannot replay run ${id}: ${err.message}`);
  }
}

// ---- Controls ----------------------------------------------------------

async function start(event) {
  event.preventDefault();
  notice("");
  const seed = $("seed").value.trim();
  const body = {
    task: $("task").value,
    method: $("method").value,
    adapter: $("adapter").value.trim() || undefined,
    noise: $("noise").value.trim() || undefined,
    seed: seed === "" ? undefined : Number(seed),
  };
  try {
    follow(await api("POST", "/runs", body));
  } catch (err) {
    notice(`the run was refused${err.field ? ` (${err.field})` : ""}: ${err.message}`);
  }
}

async function stop() {
  try {
    const r = await api("POST", "/stop", {});
    const runs = r.stopped.map((s) => `run ${s.run}${s.ok ? "" : " (not every device was made safe)"}`);
    notice(runs.length ? `stopped ${runs.join(", ")}${r.ok ? "; the robot is safe" : ""}` : "nothing was running; the robot is idle");
    $("stop").dataset.stopped = String(Number($("stop").dataset.stopped || 0) + 1);
  } catch (err) {
    notice(`STOP FAILED: ${err.message}`);
  }
}

async function refreshHistory() {
  const body = $("history").querySelector("tbody");
  try {
    const rows = await api("GET", "/history?limit=30");
    body.replaceChildren(...rows.map((r) => el("tr", { "data-run": r.id },
      el("td", {}, r.id),
      el("td", {}, new Date(Number(r.started_at) * 1000).toLocaleString()),
      el("td", {}, r.task || r.instruction),
      el("td", {}, r.method),
      el("td", {}, r.seed ?? "—"),
      el("td", {}, r.status),
      el("td", {}, el("button", { type: "button", class: "replay", onclick: () => replay(r.id) }, "replay")))));
    $("history-note").textContent = rows.length ? "" : "no run recorded yet";
  } catch (err) {
    $("history-note").textContent = err.message;
  }
}

async function loadEval() {
  const box = $("eval");
  try {
    const ev = await api("GET", "/eval");
    const p = ev.report.provenance;
    const parts = [el("p", {}, `${p.protocol}: ${p.episodes_recorded} episodes recorded. `,
      el("a", { href: "/eval/report.html", target: "_blank", onclick: openReport }, "full report"))];
    for (const name of ev.plots) {
      const img = el("img", { alt: name, "data-plot": name });
      parts.push(img);
      fetchedImage(img, `/eval/plots/${encodeURIComponent(name)}`);
    }
    for (const t of ev.report.tables) {
      if (!t.rows.length) continue;
      const cell = (c) => (c.withheld ? "oracle" : c.ours ? c.ours.mean.toFixed(1) : "—") +
        (c.paper ? ` (paper ${c.paper.mean.toFixed(1)})` : "");
      parts.push(el("h3", {}, t.title), el("table", {},
        el("tr", {}, el("th"), ...t.columns.map((c) => el("th", {}, c))),
        ...t.rows.map((r) => el("tr", {}, el("th", {}, r.label), ...r.cells.map((c) => el("td", {}, cell(c)))))));
    }
    box.replaceChildren(...parts);
  } catch (err) {
    box.replaceChildren(el("span", { class: "muted" }, err.message));
  }
}

/// An image from the API, fetched with the token (an `<img src>` cannot
/// carry one).
async function fetchedImage(img, path) {
  try {
    const r = await authorised(path, {});
    if (!r.ok) throw new Error(`${r.status}`);
    img.src = URL.createObjectURL(await r.blob());
  } catch (err) {
    img.alt = `${img.alt}: ${err.message}`;
  }
}

/// The evaluation report in a new tab, fetched with the token.
async function openReport(event) {
  if (!auth.token) return;
  event.preventDefault();
  const tab = window.open("", "_blank");
  const r = await authorised("/eval/report.html", {});
  const url = URL.createObjectURL(new Blob([await r.text()], { type: "text/html" }));
  if (tab) tab.location = url;
}

function useToken(event) {
  event.preventDefault();
  auth.token = $("token").value.trim();
  if (auth.token) sessionStorage.setItem("momastage-token", auth.token);
  else sessionStorage.removeItem("momastage-token");
  $("token").value = "";
  $("token-form").hidden = true;
  notice("");
  load();
}

function init() {
  $("start-form").addEventListener("submit", start);
  $("stop").addEventListener("click", stop);
  $("history-refresh").addEventListener("click", refreshHistory);
  $("token-form").addEventListener("submit", useToken);
  load();
}

/// Read the catalogue, the history and any live run; again after a token
/// is given.
async function load() {
  try {
    const [scene, tasks, doc, plugins] = await Promise.all([
      api("GET", "/scene"), api("GET", "/tasks"), api("GET", "/graph"), api("GET", "/plugins")]);
    $("scene-name").textContent = scene.name;
    $("task").replaceChildren(...tasks.map((t) => el("option", { value: t.id }, `${t.id} (${t.tier})`)));
    const describe = () => {
      const t = tasks.find((x) => x.id === $("task").value);
      $("task-instruction").textContent = t ? t.instruction : "";
    };
    $("task").addEventListener("change", describe);
    describe();
    const adapters = new Set(["offline", ...plugins.filter((p) => p.kind === "vlm-adapter").map((p) => p.name)]);
    $("adapters").replaceChildren(...[...adapters].map((a) => el("option", { value: a })));
    drawGraph(doc);
    document.body.dataset.ready = "true";
  } catch (err) {
    notice(`the catalogue could not be read: ${err.message}`);
  }
  refreshHistory();
  loadEval();
  const live = (await api("GET", "/runs").catch(() => [])).find((r) => !r.ended);
  if (live) follow(live);
}

init();
