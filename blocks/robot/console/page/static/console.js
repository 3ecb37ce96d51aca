// The robot console page: live plots from the WebSocket stream, the operator's commands.
"use strict";

const WINDOW_S = 30;                       // seconds of signals on the time plots
const params = new URLSearchParams(location.search);
const token = params.get("token");
const data = { t: [], cols: {}, columns: [], layout: {}, frames: 0 };   // every sample received
const plots = {};
window.consoleData = data;                 // read by the browser tests
window.consolePlots = plots;
let ws, role = "viewer", nextId = 1, status = {};
const pending = new Map();

function $(id) { return document.getElementById(id); }

function connect() {
  const url = new URL("ws", location.href);
  url.protocol = location.protocol === "https:" ? "wss:" : "ws:";
  if (token) url.searchParams.set("token", token);
  ws = new WebSocket(url);
  ws.onmessage = (ev) => receive(JSON.parse(ev.data));
  ws.onclose = () => { show("connection lost: reconnecting…", true); setTimeout(connect, 1000); };
}

function receive(msg) {
  if (msg.type === "hello") {
    data.columns = msg.columns; data.layout = msg.layout || {};
    data.t = []; data.cols = {};
    for (const c of msg.columns) data.cols[c] = [];
    append(msg.t, msg.rows);
    setRole(msg.role);
    $("backend").textContent = msg.title;
    buildPlots();
    if (!diagramShown) {
      diagramShown = true;
      cosimDiagram.attach($("diagram"), { token, latest, onPick: pick });
    }
    show("connected");
  } else if (msg.type === "data") {
    data.frames++;
    append(msg.t, msg.rows);
  } else if (msg.type === "status") {
    status = msg; window.consoleStatus = msg; setRole(msg.role); showStatus(msg);
  } else if (msg.type === "reply") {
    const done = pending.get(msg.id);
    pending.delete(msg.id);
    show(msg.message || (msg.ok ? "ok" : "refused"), !msg.ok);
    if (done) done(msg);
  }
}

function append(times, rows) {
  for (let k = 0; k < times.length; k++) {
    data.t.push(times[k]);
    const row = rows[k];
    for (let i = 0; i < data.columns.length; i++) data.cols[data.columns[i]].push(row[i]);
  }
  drawSoon();
}

function send(cmd) {
  return new Promise((resolve) => {
    if (!ws || ws.readyState !== 1) { show("not connected", true); resolve({ ok: false }); return; }
    const id = nextId++;
    pending.set(id, resolve);
    ws.send(JSON.stringify({ type: "command", id, cmd }));
  });
}

function show(text, refused = false) {
  const m = $("message");
  m.textContent = text;
  m.className = refused ? "refused" : "";
}

function setRole(r) {
  role = r;
  $("role").textContent = r;
  $("role").className = "role " + r;
  document.body.classList.toggle("viewer", r !== "operator");
  $("take-control").hidden = r === "operator" || status.operator;
}

function light(name, on, bad = false) {
  const el = $("light-" + name);
  el.classList.toggle("on", !!on && !bad);
  el.classList.toggle("bad", !!on && bad);
}

function showStatus(s) {
  $("backend").textContent = s.backend;
  const mode = s.mode;
  $("mode").textContent = mode;
  $("mode").className = "mode " + mode;
  $("estop").classList.toggle("latched", s.latched);
  $("reset").disabled = !s.latched;
  const ax = s.axes || {};
  light("enabled", ax.enabled);
  light("fault", ax.fault || s.error, true);
  light("watchdog", ax.watchdog, true);
  light("in_position", s.in_position);
  const late = (s.timing && s.timing.late) || 0;
  $("late").textContent = late;
  light("late", late > 0, true);
  if (s.timing && s.timing.period) {
    $("timing").textContent = `period ${(1e3 * s.timing.period).toFixed(2)} ms, jitter ${(1e3 * s.timing.jitter).toFixed(2)} ms`;
  }
  $("readout").textContent =
    `t = ${s.t.toFixed(2)} s\nq_ref = ${fmt(s.q_ref_deg)} deg\nq     = ${fmt(s.qa_deg)} deg\n` +
    `tool  = ${fmt(s.tool_cm)} cm` + (s.error ? `\nerror: ${s.error}` : "");
  if (s.gains && s.gains.P && !gainsEdited) fillGains(s.gains);
  const why = mode === "fault" && s.info && s.info.message;     // the loop died: say why, once
  if (why && why !== faultShown) { faultShown = why; show(why, true); }
}
let faultShown = null;

function fmt(v) { return v ? v.map((x) => x.toFixed(2).padStart(8)).join(" ") : "–"; }

// -- the diagram: live values of its wires, picked signals plotted -------------------------
let diagramShown = false;
data.picked = [];                          // signals clicked on the diagram, plotted together

function columnsOf(signal) {
  if (data.cols[signal]) return [signal];
  const found = [];
  for (let i = 1; data.cols[`${signal}[${i}]`]; i++) found.push(`${signal}[${i}]`);
  return found;
}

function latest(signal) {
  const names = columnsOf(signal);
  if (!names.length || !data.t.length) return null;
  return names.map((c) => data.cols[c][data.cols[c].length - 1]);
}

function pick(signal) {
  if (!columnsOf(signal).length) { show(`${signal} is not streamed: log it in the diagram`, true); return false; }
  if (!data.picked.includes(signal)) data.picked.push(signal);
  const el = $("plot-picked");
  el.innerHTML = "";
  const s = [{}];
  const palette = ["#1e88e5", "#e53935", "#43a047", "#fb8c00", "#8e24aa", "#00897b"];
  for (const sig of data.picked) for (const c of columnsOf(sig)) s.push({ label: c, stroke: palette[(s.length - 1) % palette.length], width: 1.5 });
  plots.picked = new uPlot({ title: "signals picked on the diagram (SI units)", width: el.clientWidth || 700,
    height: 190, series: s, scales: { x: { time: false } } }, [[]], el);
  show(`plotting ${data.picked.join(", ")}`);
  drawSoon();
  return true;
}

// -- plots ------------------------------------------------------------------------------
const COLORS = ["#1e88e5", "#e53935", "#43a047"];

function series(name, i, dash) {
  return { label: `${name}[${i + 1}]`, stroke: COLORS[i], width: 1.5, dash: dash ? [6, 4] : undefined };
}

function buildPlots() {
  const L = data.layout;
  const defs = {
    angles: { title: "joint angles (deg): reference dashed, measured solid", names: [L.q_ref, L.q], dashed: [true, false] },
    speeds: { title: "joint speeds (deg/s)", names: [L.qd], dashed: [false] },
    torques: { title: "motor torques (N.m)", names: [L.tau], dashed: [false] },
    error: { title: "following error q_ref - q (deg)", names: ["error"], dashed: [false] },
  };
  for (const [key, def] of Object.entries(defs)) {
    const el = $("plot-" + key);
    el.innerHTML = "";
    if (def.names.some((n) => !n)) { el.textContent = def.title + ": not measured on this backend"; continue; }
    const s = [{}];
    def.names.forEach((n, k) => { for (let i = 0; i < 3; i++) s.push(series(n, i, def.dashed[k])); });
    plots[key] = new uPlot({ title: def.title, width: el.clientWidth || 700, height: 190, series: s,
      scales: { x: { time: false } }, legend: { show: key === "angles" } }, [[]], el);
  }
  drawSoon();
}

function cols(name, scale = 1) {
  return [1, 2, 3].map((i) => {
    const c = data.cols[`${name}[${i}]`] || [];
    return scale === 1 ? c : c.map((v) => v * scale);
  });
}

const DEG = 180 / Math.PI;
let drawPending = false;
function drawSoon() { if (!drawPending) { drawPending = true; requestAnimationFrame(draw); } }

function draw() {
  drawPending = false;
  const L = data.layout;
  if (!L.q || !data.t.length) return;
  const tEnd = data.t[data.t.length - 1];
  let first = data.t.findIndex((t) => t >= tEnd - WINDOW_S);
  if (first < 0) first = 0;
  const cut = (a) => a.slice(first);
  const t = cut(data.t);
  const ref = cols(L.q_ref, DEG).map(cut), q = cols(L.q, DEG).map(cut);
  if (plots.angles) plots.angles.setData([t, ...ref, ...q]);
  if (plots.speeds) plots.speeds.setData([t, ...cols(L.qd, DEG * (L.qd_scale || 1)).map(cut)]);
  if (plots.torques) plots.torques.setData([t, ...cols(L.tau).map(cut)]);
  if (plots.error) plots.error.setData([t, ...ref.map((r, j) => r.map((v, k) => v - q[j][k]))]);
  if (plots.picked) plots.picked.setData([t, ...data.picked.flatMap((sig) => columnsOf(sig).map((c) => cut(data.cols[c])))]);
  drawPath("path-xy", 0, 1);
  drawPath("path-xz", 0, 2);
}

function drawPath(id, a, b) {
  const L = data.layout, cv = $(id), g = cv.getContext("2d");
  const W = cv.width, H = cv.height, span = 100 * (L.reach || 0.5) * 1.1;
  const cx = W / 2, cy = b === 2 ? H * 0.75 : H / 2, s = (W / 2) / span;
  const X = (v) => cx + 100 * v * s, Y = (v) => cy - 100 * v * s;
  g.clearRect(0, 0, W, H);
  g.strokeStyle = "#ccc"; g.lineWidth = 1;
  g.beginPath(); g.moveTo(0, Y(0)); g.lineTo(W, Y(0)); g.moveTo(X(0), 0); g.lineTo(X(0), H); g.stroke();
  // the workspace: the reach of the arm (about joint 2, at height L1 in the x-z view)
  g.strokeStyle = "#90a4ae"; g.setLineDash([4, 3]);
  g.beginPath(); g.arc(X(0), Y(b === 2 ? L.L1 : 0), 100 * L.reach * s, 0, 2 * Math.PI); g.stroke();
  g.setLineDash([]);
  const line = (name, color) => {
    const c = cols(name);
    if (!c[0].length) return;
    g.strokeStyle = color; g.lineWidth = 1.5; g.beginPath();
    for (let k = 0; k < c[0].length; k++) {
      const px = X(c[a][k]), py = Y(c[b][k]);
      k ? g.lineTo(px, py) : g.moveTo(px, py);
    }
    g.stroke();
    return [c[a][c[a].length - 1], c[b][c[b].length - 1]];
  };
  line(L.p_ref, "#fb8c00");
  const now = line(L.p, "#1e88e5");
  const mark = (p, label, color) => {
    if (!p) return;
    g.fillStyle = color; g.beginPath(); g.arc(X(p[0]), Y(p[1]), 4, 0, 2 * Math.PI); g.fill();
    g.fillText(label, X(p[0]) + 6, Y(p[1]) - 6);
  };
  const info = (status.info || {});
  if (info.start_cm) mark([info.start_cm[a] / 100, info.start_cm[b] / 100], "A", "#6d4c41");
  if (info.target_cm) mark([info.target_cm[a] / 100, info.target_cm[b] / 100], "B", "#8e24aa");
  mark(now, "", "#1e88e5");
}

// -- commands ---------------------------------------------------------------------------
function num(id) { return parseFloat($(id).value); }

let jogTimer = null;
function jogStart(joint, dir) {
  const cmd = { cmd: "jog", joint, direction: dir, speed: num("jog-speed") };
  send(cmd);
  clearInterval(jogTimer);
  jogTimer = setInterval(() => send(cmd), 100);     // keep-alive while the button is held
}
function jogStop() {
  if (jogTimer === null) return;
  clearInterval(jogTimer); jogTimer = null;
  send({ cmd: "jog_stop" });
}

for (const b of document.querySelectorAll("button.jog")) {
  const joint = parseInt(b.closest("tr").dataset.joint), dir = parseInt(b.dataset.dir);
  b.addEventListener("pointerdown", (e) => { e.preventDefault(); jogStart(joint, dir); });
  for (const ev of ["pointerup", "pointerleave", "pointercancel"]) b.addEventListener(ev, jogStop);
}
for (const b of document.querySelectorAll("button.goto")) {
  const tr = b.closest("tr");
  b.addEventListener("click", () => send({ cmd: "goto_joint", joint: parseInt(tr.dataset.joint),
    angle: parseFloat(tr.querySelector("input.angle").value), speed: num("jog-speed") }));
}
$("jm-go").addEventListener("click", () => send({ cmd: "joint_move",
  target: [num("jm-1"), num("jm-2"), num("jm-3")], speed: num("jm-speed") }));

function lineCmd(kind) {
  return { cmd: kind, target: [num("tr-x"), num("tr-y"), num("tr-z")], speed: num("tr-speed") };
}
function showLine(r) {
  $("tr-info").textContent = r.ok ? `IK branch ${r.branch}, ${r.duration.toFixed(2)} s, end ${fmt(r.end_deg)} deg`
                                  : `refused: ${r.message}`;
  $("tr-info").className = r.ok ? "" : "refused";
}
$("tr-check").addEventListener("click", () => send(lineCmd("check_line")).then(showLine));
$("tr-go").addEventListener("click", () => send(lineCmd("line")).then(showLine));
$("stop").addEventListener("click", () => send({ cmd: "stop" }));
$("estop").addEventListener("click", () => send({ cmd: "estop" }));
$("reset").addEventListener("click", () => send({ cmd: "reset" }));
$("take-control").addEventListener("click", () => {
  const id = nextId++;
  pending.set(id, (r) => show(r.message, !r.ok));
  ws.send(JSON.stringify({ type: "take_control", id }));
});

let gainsEdited = false;
for (const el of document.querySelectorAll("#gains input")) el.addEventListener("input", () => { gainsEdited = true; });
function fillGains(g) {
  for (const k of ["P", "I", "D"]) for (let i = 0; i < 3; i++) $(`g-${k}-${i + 1}`).value = g[k][i];
  $("g-ff").checked = g.feed_forward;
}
$("g-apply").addEventListener("click", () => {
  const cmd = { cmd: "gains", feed_forward: $("g-ff").checked };
  for (const k of ["P", "I", "D"]) cmd[k] = [1, 2, 3].map((i) => num(`g-${k}-${i}`));
  send(cmd).then((r) => { if (r.ok) gainsEdited = false; });
});
if (token) $("download").href = "api/record.csv?token=" + encodeURIComponent(token);

connect();
