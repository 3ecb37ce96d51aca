// The diagram editor's page: every change is an operation sent to the server, which checks
// the whole diagram and answers with the new state (text, picture, problem). No state of the
// diagram lives here but what the server sent last.
"use strict";
const $ = (id) => document.getElementById(id);
const SETTINGS = ["t_end", "solver", "rtol", "atol", "max_step", "output_interval"];
let state = null, palette = [], selected = null, wire = null, dragFrom = null, plotted = new Set(), lastRun = null;

// document.body.dataset.pending counts the operations sent and not yet shown (the page's
// busy cursor; tests wait for it to reach 0)
async function call(url, body) {
  const pending = (delta) => { document.body.dataset.pending = Number(document.body.dataset.pending || 0) + delta; };
  pending(1);
  try {
    const response = await fetch(url, body === undefined ? {} : {
      method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(body)});
    const data = await response.json();
    if (data.svg !== undefined) show(data);
    if (data.error) report(data.error);
    return data;
  } finally {
    pending(-1);
  }
}
const op = (body) => call("api/op", body);

function report(message) {
  const box = $("problem");
  box.hidden = false;
  box.textContent = message;
}

function show(next) {
  state = next;
  $("path").textContent = state.path;
  $("dirty").hidden = !state.dirty;
  $("undo").disabled = !state.can_undo;
  $("redo").disabled = !state.can_redo;
  $("conflict").hidden = !state.changed_on_disk;
  $("canvas").innerHTML = state.svg || "<p class='hint'>Drag a block from the palette here.</p>";
  $("problem").hidden = !state.problem;
  $("problem").textContent = state.problem || "";
  $("warnings").innerHTML = "";
  for (const w of state.warnings) $("warnings").insertAdjacentHTML("beforeend", `<li>${escape(w)}</li>`);
  mark(state.problem || "");
  if (selected && !state.blocks[selected]) selected = null;
  inspect();
}

function escape(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"})[c]);
}

// the problem where it is: the blocks, wires and parameters its message names
function mark(message) {
  const named = new Set([...message.matchAll(/'([^']+)'/g)].map((m) => m[1]));
  for (const g of document.querySelectorAll("#canvas .block")) {
    const name = g.dataset.block;
    if (named.has(name) || [...named].some((n) => n.startsWith(name + "."))) g.classList.add("bad");
    g.classList.toggle("selected", name === selected);
  }
  for (const g of document.querySelectorAll("#canvas .wire")) {
    if (named.has(g.dataset.src) || named.has(g.dataset.dst) || named.has(`${g.dataset.src} -> ${g.dataset.dst}`)) g.classList.add("bad");
  }
}

function inspect() {
  const form = $("block-form");
  if (!selected) { settings(form); return; }
  const block = state.blocks[selected];
  const spec = palette.find((t) => t.name === block.type) || {params: []};
  const keys = [...new Set([...spec.params.map((p) => p.key), ...Object.keys(block.params)])];
  let html = `<p><strong>${escape(selected)}</strong> (${escape(block.type)})</p>`;
  for (const key of keys) {
    const p = spec.params.find((q) => q.key === key) || {unit: "", doc: "", default: ""};
    const given = block.params[key] === undefined ? "" : block.params[key];
    const value = typeof given === "object" ? given.value : given, unit = typeof given === "object" ? given.unit : "";
    const bad = state.problem && state.problem.includes(`'${key}'`) && state.problem.includes(`'${selected}'`);
    html += `<label for="param-${key}">${escape(key)}${p.unit ? ` [${escape(p.unit)}]` : ""}</label>` +
      `<span class="row"><input id="param-${key}" data-key="${escape(key)}" value="${escape(value)}" placeholder="${escape(JSON.stringify(p.default))}"` +
      `${bad ? ' class="bad"' : ""}><input id="unit-${key}" class="unit" data-unit-of="${escape(key)}" value="${escape(unit)}" ` +
      `placeholder="${escape(p.unit || "unit")}" title="the value's unit, when it is not ${escape(p.unit || "the parameter's")}"></span>` +
      `<div class="doc">${escape(p.doc || "")}</div>`;
  }
  html += `<p><button type="button" id="remove-block">Remove block</button>` +
    (block.type === "Subsystem" ? ` <button type="button" id="open-sub">Open inside</button>` : "") + `</p>`;
  form.innerHTML = html;
  form.hidden = false;
  if ($("open-sub")) $("open-sub").onclick = () => openInside(selected);
  $("remove-block").onclick = () => { const name = selected; selected = null; op({op: "remove_block", name}); };
  const send = (key) => op({op: "set_param", block: selected, key, value: $(`param-${key}`).value, unit: $(`unit-${key}`).value});
  for (const input of form.querySelectorAll("input[data-key]")) input.addEventListener("change", () => send(input.dataset.key));
  for (const input of form.querySelectorAll("input[data-unit-of]")) input.addEventListener("change", () => send(input.dataset.unitOf));
}
$("block-form").addEventListener("submit", (e) => e.preventDefault());

// the diagram's own settings, shown when no block is selected
function settings(form) {
  let html = `<p><strong>Simulation</strong> (the [simulation] table)</p>`;
  for (const key of SETTINGS) {
    html += `<label for="setting-${key}">${key}${["t_end", "max_step", "output_interval"].includes(key) ? " [s]" : ""}</label>` +
      `<input id="setting-${key}" data-setting="${key}" value="${escape(state.simulation[key] || "")}" placeholder="default">`;
  }
  form.innerHTML = html;
  form.hidden = false;
  for (const input of form.querySelectorAll("input[data-setting]")) {
    input.addEventListener("change", () => op({op: "set_simulation", key: input.dataset.setting, value: input.value}));
  }
}

// a subsystem's inside, drawn as cosim draw --subsystem does (edited in its own file)
async function openInside(name) {
  const data = await (await fetch(`api/state?subsystem=${encodeURIComponent(name)}`)).json();
  if (data.error) { report(data.error); return; }
  $("view").innerHTML = `<p class="banner">Inside <strong>${escape(name)}</strong> (read-only here: edit its own file) ` +
    `<button type="button" id="close-sub">Close</button></p>`;
  $("canvas").innerHTML = data.inside;
  $("close-sub").onclick = () => { $("view").innerHTML = ""; show(state); };
}

// the palette: every block type, dragged onto the canvas
async function loadPalette() {
  palette = await (await fetch("api/palette")).json();
  const list = $("types");
  for (const t of palette) {
    const item = document.createElement("div");
    item.className = "type";
    item.draggable = true;
    item.dataset.type = t.name;
    item.title = t.summary;
    item.textContent = t.name;
    item.addEventListener("dragstart", (e) => e.dataTransfer.setData("text/plain", t.name));
    list.appendChild(item);
  }
  $("filter").addEventListener("input", () => {
    const f = $("filter").value.toLowerCase();
    for (const item of list.children) item.hidden = !item.dataset.type.toLowerCase().includes(f);
  });
}

const canvas = $("canvas");
canvas.addEventListener("dragover", (e) => { e.preventDefault(); canvas.classList.add("over"); });
canvas.addEventListener("dragleave", () => canvas.classList.remove("over"));
canvas.addEventListener("drop", (e) => {
  e.preventDefault();
  canvas.classList.remove("over");
  const type = e.dataTransfer.getData("text/plain");
  if (!type) return;
  let n = 1;
  while (state.blocks[`${type.toLowerCase()}${n}`]) n++;
  $("new-type").textContent = type;
  $("new-name").value = `${type.toLowerCase()}${n}`;
  $("new-block").dataset.type = type;
  $("new-block").hidden = false;
  $("new-name").select();
  $("new-name").focus();
});
$("new-block").addEventListener("submit", async (e) => {
  e.preventDefault();
  const name = $("new-name").value.trim();
  $("new-block").hidden = true;
  const data = await op({op: "add_block", name, type: $("new-block").dataset.type});
  if (!data.error) { selected = name; inspect(); mark(state.problem || ""); }
});
$("new-cancel").onclick = () => { $("new-block").hidden = true; };

// blocks are selected by a click; wires drawn from an output pin to an input pin
const portOf = (pin) => `${pin.closest(".block").dataset.block}.${pin.dataset.port}`;
canvas.addEventListener("mousedown", (e) => {
  const pin = e.target.closest(".pin.out");
  if (pin) { dragFrom = portOf(pin); e.preventDefault(); }
});
canvas.addEventListener("mouseover", (e) => {
  const pin = e.target.closest(".pin.in");
  if (pin && dragFrom) pin.classList.add("target");
});
canvas.addEventListener("mouseout", (e) => {
  const pin = e.target.closest(".pin.in");
  if (pin) pin.classList.remove("target");
});
document.addEventListener("mouseup", (e) => {
  const from = dragFrom;
  dragFrom = null;
  const pin = e.target.closest && e.target.closest("#canvas .pin.in");
  if (from && pin) op({op: "connect", src: from, dst: portOf(pin)});
});
canvas.addEventListener("click", (e) => {
  if (e.target.closest(".pin")) return;
  const w = e.target.closest(".wire");
  if (w) {
    wire = {src: w.dataset.src, dst: w.dataset.dst};
    $("wire-name").textContent = `${wire.src} -> ${wire.dst} (${w.dataset.label || ""})`;
    $("wire-form").hidden = false;
    plotted.add(w.dataset.signal || w.dataset.src);
    if (lastRun) plot(lastRun);
    return;
  }
  const g = e.target.closest(".block");
  selected = g ? g.dataset.block : null;
  $("wire-form").hidden = true;
  inspect();
  mark(state.problem || "");
});
$("wire-remove").onclick = () => { $("wire-form").hidden = true; op({op: "disconnect", ...wire}); };

// the file: undo, redo, save, reload; a change on disk is shown, never overwritten
$("undo").onclick = () => call("api/undo", {});
$("redo").onclick = () => call("api/redo", {});
$("save").onclick = () => call("api/save", {});
$("reload").onclick = () => call("api/reload", {});
$("take-disk").onclick = () => call("api/reload", {});
document.addEventListener("keydown", (e) => {
  if (!(e.ctrlKey || e.metaKey) || e.target.tagName === "INPUT") return;
  const action = {z: "api/undo", y: "api/redo", s: "api/save"}[e.key.toLowerCase()];
  if (action) { e.preventDefault(); call(action, {}); }
});
setInterval(async () => {
  const next = await (await fetch("api/state")).json();
  if (next.changed_on_disk !== state.changed_on_disk) $("conflict").hidden = !next.changed_on_disk;
  state.changed_on_disk = next.changed_on_disk;
}, 1500);

// run and plot: the logged signals, and any wire clicked
$("run").onclick = async () => {
  const data = await call("api/run", {});
  if (data.error) return;
  lastRun = data;
  if (!plotted.size) for (const name of Object.keys(data.signals)) plotted.add(name);
  plot(data);
};

function plot(run) {
  $("plot-wrap").hidden = false;
  const names = Object.keys(run.signals).filter((n) => plotted.has(n) || [...plotted].some((p) => n.startsWith(p + "[")));
  $("signals").innerHTML = Object.keys(run.signals).map((n) =>
    `<label><input type="checkbox" data-signal="${escape(n)}"${names.includes(n) ? " checked" : ""}> ${escape(n)} ${escape(run.signals[n].unit)}</label>`).join("");
  for (const box of $("signals").querySelectorAll("input")) {
    box.onchange = () => { box.checked ? plotted.add(box.dataset.signal) : plotted.delete(box.dataset.signal); plot(run); };
  }
  const svg = $("plot"), W = 760, H = 260, M = 40, t = run.time;
  const values = names.flatMap((n) => run.signals[n].values.filter((v) => v !== null));
  const lo = Math.min(...values, 0), hi = Math.max(...values, 1e-12);
  const x = (v) => M + (W - 2 * M) * (v - t[0]) / ((t[t.length - 1] - t[0]) || 1);
  const y = (v) => H - M - (H - 2 * M) * (v - lo) / ((hi - lo) || 1);
  const colors = ["#1565c0", "#c62828", "#2e7d32", "#6a1b9a", "#ef6c00", "#00838f"];
  let html = `<line x1="${M}" y1="${H - M}" x2="${W - M}" y2="${H - M}" stroke="#999"/><text x="${M}" y="${H - 12}" font-size="11">${t[0]} s</text>` +
    `<text x="${W - M}" y="${H - 12}" font-size="11" text-anchor="end">${t[t.length - 1]} s</text>` +
    `<text x="4" y="${M}" font-size="11">${hi.toPrecision(3)}</text><text x="4" y="${H - M}" font-size="11">${lo.toPrecision(3)}</text>`;
  names.forEach((n, i) => {
    const pts = run.signals[n].values.map((v, k) => v === null ? "" : `${x(t[k]).toFixed(1)},${y(v).toFixed(1)}`).join(" ");
    html += `<polyline class="trace" data-signal="${escape(n)}" fill="none" stroke="${colors[i % colors.length]}" stroke-width="1.5" points="${pts}"/>` +
      `<text x="${W - M + 4}" y="${M + 14 * i}" font-size="11" fill="${colors[i % colors.length]}">${escape(n)}</text>`;
  });
  svg.innerHTML = html;
}

loadPalette().then(() => call("api/state"));
