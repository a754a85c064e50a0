// centerloc3d annotate: the page. The server sends each frame's 3x4 camera matrix P; the page projects the
// boxes with it for drawing (s (u, v, 1) = P (x, y, z, 1), docs/architecture.md "One camera model") and the
// server recomputes every saved value from the camera. A box is the base point (vertex 1) on the road
// (x, y, z = 0), l, w, h, yaw and the side it is seen on (docs/architecture.md "One box and one vertex order").
"use strict";

const STEP = { move: 0.1, size: 0.1, yaw: Math.PI / 180 };
const FINE = 0.1;                       // Shift multiplies the steps by this
const COLORS = { Car: "#22d3ee", Truck: "#f97316", Bus: "#a3e635" };
const STALE = ["score", "visibility", "truncation"];   // tags that no longer hold once a box is edited

const app = { info: null, index: 0, frames: {}, selected: -1, type: "Car", drag: null, image: null };
const $ = (id) => document.getElementById(id);

// ------------------------------------------------------------------ geometry (metres, pixels)
function normYaw(yaw) {                 // modulo pi into (-pi/2, pi/2]: a box turned by pi is the same box
  let y = yaw % Math.PI;
  if (y <= -Math.PI / 2) y += Math.PI; else if (y > Math.PI / 2) y -= Math.PI;
  return y;
}

function vertices(b) {                  // (8, 3) in the official order
  const s = b.perspective === "right" ? 1 : -1;
  const ax = -Math.sin(b.yaw), ay = Math.cos(b.yaw);        // length axis
  const rx = ay, ry = -ax;                                   // right axis
  const v1 = [b.x, b.y], v0 = [b.x - s * b.w * rx, b.y - s * b.w * ry];
  const v2 = [v1[0] + b.l * ax, v1[1] + b.l * ay], v3 = [v0[0] + b.l * ax, v0[1] + b.l * ay];
  const bottom = [v0, v1, v2, v3];
  return bottom.map((p) => [p[0], p[1], 0]).concat(bottom.map((p) => [p[0], p[1], b.h]));
}

function project(P, X) {                // -> [u, v, depth]
  const r = (i) => P[i][0] * X[0] + P[i][1] * X[1] + P[i][2] * X[2] + P[i][3];
  const s = r(2);
  return [r(0) / s, r(1) / s, s * app.depthSign];
}

function toRoad(P, u, v) {              // the road point (z = 0) seen at pixel (u, v), or null above the horizon
  const a11 = P[0][0] - P[2][0] * u, a12 = P[0][1] - P[2][1] * u;
  const a21 = P[1][0] - P[2][0] * v, a22 = P[1][1] - P[2][1] * v;
  const b1 = u * P[2][3] - P[0][3], b2 = v * P[2][3] - P[1][3];
  const d = a11 * a22 - a12 * a21;
  const x = (b1 * a22 - b2 * a12) / d, y = (-b1 * a21 + b2 * a11) / d;
  if (!isFinite(x) || !isFinite(y) || project(P, [x, y, 0])[2] <= 0) return null;
  return [x, y];
}

function det3(M) {
  return M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
         M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0]);
}

function hull(points) {                 // convex hull (monotone chain) of [u, v] points
  const p = points.slice().sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const lower = [], upper = [];
  for (const q of p) { while (lower.length >= 2 && cross(lower[lower.length - 2], lower[lower.length - 1], q) <= 0) lower.pop(); lower.push(q); }
  for (const q of p.reverse()) { while (upper.length >= 2 && cross(upper[upper.length - 2], upper[upper.length - 1], q) <= 0) upper.pop(); upper.push(q); }
  return lower.slice(0, -1).concat(upper.slice(0, -1));
}

function inside(poly, u, v) {
  let hit = false;
  for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    const [xi, yi] = poly[i], [xj, yj] = poly[j];
    if ((yi > v) !== (yj > v) && u < ((xj - xi) * (v - yi)) / (yj - yi) + xi) hit = !hit;
  }
  return hit;
}

// ------------------------------------------------------------------ server
async function api(path, body) {
  const opts = body === undefined ? {} : { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) };
  const res = await fetch(path, opts);
  let data;
  try { data = await res.json(); } catch (e) { throw new Error(`${res.status} ${res.statusText}: not a JSON answer`); }
  if (!res.ok) throw new Error(data.error || `${res.status} ${res.statusText}`);
  return data;
}

function showError(message) { const e = $("error"); e.textContent = message || ""; e.hidden = !message; }
function status(message) { $("status").textContent = message; }

// ------------------------------------------------------------------ frame state
function current() { return app.frames[app.info.frames[app.index].id]; }

function boxes() { return current().boxes; }

function edit(change) {                 // every change goes through here: undo point, stale tags, redraw
  const f = current();
  f.undo.push(JSON.stringify(f.boxes));
  if (f.undo.length > 200) f.undo.shift();
  change(f);
  f.dirty = true;
  render();
}

function editSelected(change) {
  if (app.selected < 0 || app.selected >= boxes().length) { status("select a box first (click it, or Tab)"); return; }
  edit((f) => {
    const b = f.boxes[app.selected], yaw = b.yaw;
    change(b);
    b.yaw = normYaw(b.yaw);
    if (b.yaw !== yaw) delete b.angle;  // the file's veh_angle no longer holds: the server writes 180 + yaw
    for (const k of STALE) delete b.extra[k];
  });
}

async function loadFrame(id) {
  if (app.frames[id] && app.frames[id].payload) return app.frames[id];
  const payload = await api(`/api/frames/${encodeURIComponent(id)}`);
  for (const b of payload.boxes) b.extra = b.extra || {};
  app.frames[id] = { payload, boxes: payload.boxes, undo: [], dirty: payload.source === "predicted", source: payload.source };
  return app.frames[id];
}

async function show(index) {
  const n = app.info.frames.length;
  index = Math.max(0, Math.min(n - 1, index));
  const id = app.info.frames[index].id;
  document.body.dataset.ready = "";
  showError("");
  let f;
  try {
    f = await loadFrame(id);
  } catch (e) {
    app.index = index;
    $("frame-select").value = String(index);
    app.image = null;
    $("canvas").width = 640; $("canvas").height = 80;
    render();
    showError(`frame ${id}: ${e.message}`);
    document.body.dataset.ready = id;
    return;
  }
  app.index = index;
  app.selected = f.boxes.length ? 0 : -1;
  app.depthSign = det3(f.payload.P) > 0 ? 1 : -1;
  const img = new Image();
  await new Promise((resolve) => {
    img.onload = resolve;
    img.onerror = () => { showError(`frame ${id}: the image could not be loaded`); resolve(); };
    img.src = `/api/frames/${encodeURIComponent(id)}/image`;
  });
  app.image = img.complete && img.naturalWidth ? img : null;
  const c = $("canvas");
  c.width = f.payload.image_size[0];
  c.height = f.payload.image_size[1];
  $("frame-select").value = String(index);
  if (f.payload.warning) showError(f.payload.warning);
  render();
  document.body.dataset.ready = id;
}

// ------------------------------------------------------------------ drawing
function render() {
  const c = $("canvas"), ctx = c.getContext("2d");
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#111827";
  ctx.fillRect(0, 0, c.width, c.height);
  const f = app.frames[app.info.frames[app.index].id];
  renderPanel();
  if (!f || !f.payload) return;
  if (app.image) ctx.drawImage(app.image, 0, 0);
  ctx.translate(0.5, 0.5);               // pixel coordinates are pixel centres (OpenCV)
  const lw = Math.max(1, c.width / 960);
  // the metric grid on the road and the horizon: a wrong camera shows at once
  ctx.lineWidth = lw;
  for (const line of f.payload.grid.lines) {
    ctx.strokeStyle = line.value === 0 ? "rgba(255,255,255,0.75)" : "rgba(255,255,255,0.3)";
    ctx.beginPath();
    line.points.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
    ctx.stroke();
  }
  ctx.fillStyle = "rgba(255,255,255,0.85)";
  ctx.font = `${Math.round(11 * lw)}px sans-serif`;
  let lastLabel = null;                  // the distances along the road, where they do not overlap
  const ys = f.payload.grid.lines.filter((l) => l.axis === "y" && l.anchor && l.value % 10 === 0);
  for (const line of ys.sort((a, b) => a.value - b.value)) {
    const p = line.anchor;
    if (p[0] < 0 || p[1] < 0 || p[0] >= c.width || p[1] >= c.height) continue;
    if (lastLabel && Math.abs(p[1] - lastLabel[1]) < 14 * lw && Math.abs(p[0] - lastLabel[0]) < 40 * lw) continue;
    ctx.fillText(`${line.value} m`, p[0] + 3, p[1] - 3);
    lastLabel = p;
  }
  if (f.payload.horizon) {
    const [a, b] = f.payload.horizon;
    ctx.strokeStyle = "#facc15"; ctx.setLineDash([8 * lw, 6 * lw]); ctx.lineWidth = 1.5 * lw;
    ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke(); ctx.setLineDash([]);
    ctx.fillStyle = "#facc15"; ctx.fillText("horizon", a[0] + 4, a[1] + 14 * lw);
  }
  f.boxes.forEach((b, i) => drawBox(ctx, f.payload.P, b, i === app.selected, lw));
}

function drawBox(ctx, P, b, selected, lw) {
  const uv = vertices(b).map((X) => project(P, X));
  if (uv.some((p) => p[2] <= 0)) return;
  const edges = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]];
  const path = () => {
    ctx.beginPath();
    for (const [i, j] of edges) { ctx.moveTo(uv[i][0], uv[i][1]); ctx.lineTo(uv[j][0], uv[j][1]); }
  };
  if (selected) { ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 4.5 * lw; path(); ctx.stroke(); }
  ctx.strokeStyle = COLORS[b.type] || "#fff";
  ctx.lineWidth = (selected ? 2.5 : 1.3) * lw;
  path();
  ctx.stroke();
  if (selected) {
    ctx.fillStyle = "rgba(255,255,255,0.12)";
    ctx.beginPath();
    hull(uv).forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
    ctx.fill();
  }
  ctx.fillStyle = "#ef4444";            // the base point: vertex 1
  ctx.beginPath(); ctx.arc(uv[1][0], uv[1][1], (selected ? 4 : 2.5) * lw, 0, 2 * Math.PI); ctx.fill();
}

function renderPanel() {
  const entry = app.info.frames[app.index], f = app.frames[entry.id];
  const n = f && f.payload ? f.boxes.length : 0;
  $("box-count").textContent = `(${n} box${n === 1 ? "" : "es"})`;
  $("frame-state").textContent = !f || !f.payload ? "" : f.dirty ? `unsaved (${f.source})` : f.source === "saved" ? "saved" : "new";
  [...$("frame-select").options].forEach((o, i) => {
    const fi = app.frames[app.info.frames[i].id];
    o.textContent = `${i + 1}/${app.info.frames.length} ${app.info.frames[i].id}${app.info.frames[i].saved ? " \u2713" : ""}${fi && fi.dirty ? " *" : ""}`;
  });
  const b = f && f.payload ? f.boxes[app.selected] : undefined;
  const fields = { l: "l", w: "w", h: "h", x: "x", y: "y" };
  for (const [k, name] of Object.entries(fields)) {
    const el = $(`f-${k}`);
    el.disabled = !b;
    if (document.activeElement !== el) el.value = b ? round(b[name], 3) : "";
  }
  for (const k of ["yaw", "type", "perspective"]) $(`f-${k}`).disabled = !b;
  if (document.activeElement !== $("f-yaw")) $("f-yaw").value = b ? round((b.yaw * 180) / Math.PI, 2) : "";
  if (b) { $("f-type").value = b.type; $("f-perspective").value = b.perspective; }
  $("delete").disabled = !b;
  $("undo").disabled = !f || !f.undo || !f.undo.length;
}

function round(x, d) { const k = 10 ** d; return Math.round(x * k) / k; }

function renderProgress(p) {
  $("progress").textContent = `${p.done} of ${p.frames} frames done` + (p.unreadable.length ? `, ${p.unreadable.length} unreadable` : "");
  const t = $("per-type");
  t.textContent = "";
  for (const [type, count] of Object.entries(p.objects)) {
    const row = t.insertRow(); row.dataset.type = type;
    row.insertCell().textContent = type; row.insertCell().textContent = String(count);
  }
  const done = new Set(p.done_ids);
  app.info.frames.forEach((fr) => { fr.saved = done.has(fr.id); });
}

// ------------------------------------------------------------------ actions
function eventPixel(ev) {               // the image pixel under the mouse (pixel centres at integers)
  const c = $("canvas"), r = c.getBoundingClientRect();
  return [((ev.clientX - r.left) * c.width) / r.width - 0.5, ((ev.clientY - r.top) * c.height) / r.height - 0.5];
}

function boxAt(u, v) {
  const f = current();
  for (let k = 0; k < f.boxes.length; k++) {
    const i = (app.selected + k) % f.boxes.length;   // the selected box first
    if (i < 0) continue;
    const uv = vertices(f.boxes[i]).map((X) => project(f.payload.P, X));
    if (uv.every((p) => p[2] > 0) && inside(hull(uv), u, v)) return i;
  }
  return -1;
}

function newBox(type, ground) {
  const [l, w, h] = app.info.priors[type];
  return { type, x: ground[0], y: ground[1], l, w, h, yaw: 0, perspective: ground[0] >= 0 ? "right" : "left", extra: {} };
}

function onMouseDown(ev) {
  const f = current();
  if (!f || !f.payload || ev.button !== 0) return;
  $("canvas").focus();
  const [u, v] = eventPixel(ev);
  const ground = toRoad(f.payload.P, u, v);
  const hit = boxAt(u, v);
  if (hit >= 0) {
    app.selected = hit;
    render();
    if (ground) app.drag = { start: ground, x: f.boxes[hit].x, y: f.boxes[hit].y, moved: false };
    return;
  }
  if (!ground) { status("that pixel is at or above the horizon: click the road"); return; }
  edit((fr) => { fr.boxes.push(newBox(app.type, ground)); });
  app.selected = f.boxes.length - 1;
  status(`placed a ${app.type} at x ${ground[0].toFixed(2)} m, y ${ground[1].toFixed(2)} m`);
  render();
}

function onMouseMove(ev) {
  if (!app.drag) return;
  const f = current();
  const [u, v] = eventPixel(ev);
  const ground = toRoad(f.payload.P, u, v);
  if (!ground) return;
  const d = app.drag;
  if (!d.moved) { f.undo.push(JSON.stringify(f.boxes)); d.moved = true; }
  const b = f.boxes[app.selected];
  b.x = d.x + (ground[0] - d.start[0]);
  b.y = d.y + (ground[1] - d.start[1]);
  for (const k of STALE) delete b.extra[k];
  f.dirty = true;
  render();
}

function onMouseUp() { app.drag = null; }

function onWheel(ev) {
  if (app.selected < 0) return;
  ev.preventDefault();
  const step = STEP.yaw * (ev.shiftKey ? FINE : 1);
  editSelected((b) => { b.yaw += ev.deltaY < 0 ? step : -step; });
}

function setType(type) {
  app.type = type;
  const radio = document.querySelector(`input[name=type][value=${type}]`);
  if (radio) radio.checked = true;
}

function changeType(type) {
  setType(type);
  if (app.selected >= 0) editSelected((b) => { b.type = type; [b.l, b.w, b.h] = app.info.priors[type]; });
}

function flipSide(b) {                  // the same footprint seen on the other side: vertex 0 becomes vertex 1
  const s = b.perspective === "right" ? 1 : -1;
  const rx = Math.cos(b.yaw), ry = Math.sin(b.yaw);
  b.x -= s * b.w * rx; b.y -= s * b.w * ry;
  b.perspective = s > 0 ? "left" : "right";
}

function undo() {
  const f = current();
  if (!f.undo.length) { status("nothing to undo"); return; }
  f.boxes = JSON.parse(f.undo.pop());
  f.dirty = true;
  if (app.selected >= f.boxes.length) app.selected = f.boxes.length - 1;
  status("undone");
  render();
}

function deleteSelected() {
  if (app.selected < 0) return;
  edit((f) => { f.boxes.splice(app.selected, 1); });
  app.selected = Math.min(app.selected, boxes().length - 1);
  render();
}

async function copyPrevious() {
  if (app.index === 0) { status("the first frame has no previous frame"); return; }
  let prev;
  try { prev = await loadFrame(app.info.frames[app.index - 1].id); } catch (e) { showError(e.message); return; }
  const copies = JSON.parse(JSON.stringify(prev.boxes));
  for (const b of copies) for (const k of STALE) delete b.extra[k];
  edit((f) => { f.boxes.push(...copies); });
  app.selected = boxes().length - 1;
  status(`copied ${copies.length} box(es) from ${app.info.frames[app.index - 1].id}`);
  render();
}

async function preannotate() {
  const id = app.info.frames[app.index].id;
  status("pre-annotating...");
  try {
    const data = await api(`/api/frames/${encodeURIComponent(id)}/predict`, {});
    for (const b of data.boxes) b.extra = b.extra || {};
    edit((f) => { f.boxes = data.boxes; f.source = "predicted"; });
    app.selected = data.boxes.length ? 0 : -1;
    status(`${data.boxes.length} detection(s): correct them, then save`);
    render();
  } catch (e) { showError(e.message); status(""); }
}

async function save() {
  const id = app.info.frames[app.index].id, f = current();
  if (!f || !f.payload) return;
  status("saving...");
  try {
    const res = await api(`/api/frames/${encodeURIComponent(id)}/save`, { boxes: f.boxes });
    f.dirty = false; f.source = "saved";
    showError("");
    renderProgress(res.progress);
    status(`saved ${res.saved} (${res.objects} object${res.objects === 1 ? "" : "s"})` + (res.backup ? `; previous version kept as ${res.backup}` : ""));
    render();
  } catch (e) { showError(`not saved: ${e.message}`); status(""); }
}

function onKey(ev) {
  if (ev.target.closest && ev.target.closest("input, select, textarea")) return;
  if (!app.info || !current() || !current().payload) {
    if (["n", "PageDown"].includes(ev.key)) show(app.index + 1);
    if (["b", "PageUp"].includes(ev.key)) show(app.index - 1);
    return;
  }
  const k = ev.key, fine = ev.shiftKey ? FINE : 1, lower = k.length === 1 ? k.toLowerCase() : k;
  if ((ev.ctrlKey || ev.metaKey) && lower === "s") { ev.preventDefault(); save(); return; }
  if ((ev.ctrlKey || ev.metaKey) && lower === "z") { ev.preventDefault(); undo(); return; }
  if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
  const size = STEP.size * fine, move = STEP.move * fine, yaw = STEP.yaw * fine;
  const actions = {
    ArrowLeft: () => editSelected((b) => { b.x -= move; }),
    ArrowRight: () => editSelected((b) => { b.x += move; }),
    ArrowUp: () => editSelected((b) => { b.y += move; }),
    ArrowDown: () => editSelected((b) => { b.y -= move; }),
    q: () => editSelected((b) => { b.l += size; }),
    a: () => editSelected((b) => { b.l = Math.max(0.1, b.l - size); }),
    w: () => editSelected((b) => { b.w += size; }),
    s: () => editSelected((b) => { b.w = Math.max(0.1, b.w - size); }),
    e: () => editSelected((b) => { b.h += size; }),
    d: () => editSelected((b) => { b.h = Math.max(0.1, b.h - size); }),
    r: () => editSelected((b) => { b.yaw += yaw; }),
    f: () => editSelected((b) => { b.yaw -= yaw; }),
    v: () => editSelected(flipSide),
    1: () => changeType(app.info.types[0]),
    2: () => changeType(app.info.types[1]),
    3: () => changeType(app.info.types[2]),
    Delete: deleteSelected,
    Backspace: deleteSelected,
    Escape: () => { app.selected = -1; render(); },
    Tab: () => { const n = boxes().length; app.selected = n ? (app.selected + 1) % n : -1; render(); },
    c: copyPrevious,
    z: undo,
    n: () => show(app.index + 1),
    PageDown: () => show(app.index + 1),
    b: () => show(app.index - 1),
    PageUp: () => show(app.index - 1),
  };
  const action = actions[lower];
  if (action) { ev.preventDefault(); action(); }
}

function onField(ev) {
  const name = ev.target.id.slice(2);
  if (app.selected < 0) return;
  if (name === "type") { changeType(ev.target.value); return; }
  if (name === "perspective") { if (boxes()[app.selected].perspective !== ev.target.value) editSelected(flipSide); return; }
  const value = parseFloat(ev.target.value);
  if (!isFinite(value)) { status(`${name}: not a number`); return; }
  if (["l", "w", "h"].includes(name) && value <= 0) { status(`${name} must be > 0 m`); return; }
  editSelected((b) => { b[name] = name === "yaw" ? (value * Math.PI) / 180 : value; });
}

// ------------------------------------------------------------------ start
async function start() {
  try {
    app.info = await api("/api/info");
  } catch (e) {
    showError(e.message);
    return;
  }
  $("root").textContent = app.info.root;
  const types = $("types"), ftype = $("f-type");
  for (const t of app.info.types) {
    const label = document.createElement("label");
    const radio = document.createElement("input");
    radio.type = "radio"; radio.name = "type"; radio.value = t; radio.addEventListener("change", () => setType(t));
    label.append(radio, ` ${t}`);
    types.append(label);
    const opt = document.createElement("option"); opt.textContent = t; ftype.append(opt);
  }
  setType(app.info.types[0]);
  app.info.frames.forEach((fr, i) => {
    const o = document.createElement("option"); o.value = String(i); $("frame-select").append(o);
  });
  $("preannotate").hidden = !app.info.checkpoint;
  renderProgress(app.info.progress);
  const c = $("canvas");
  c.addEventListener("mousedown", onMouseDown);
  window.addEventListener("mousemove", onMouseMove);
  window.addEventListener("mouseup", onMouseUp);
  c.addEventListener("wheel", onWheel, { passive: false });
  document.addEventListener("keydown", onKey);
  $("prev").addEventListener("click", () => show(app.index - 1));
  $("next").addEventListener("click", () => show(app.index + 1));
  $("frame-select").addEventListener("change", (ev) => show(parseInt(ev.target.value, 10)));
  $("undo").addEventListener("click", undo);
  $("delete").addEventListener("click", deleteSelected);
  $("copy-prev").addEventListener("click", copyPrevious);
  $("preannotate").addEventListener("click", preannotate);
  $("save").addEventListener("click", save);
  for (const el of document.querySelectorAll("#box-form input, #box-form select")) el.addEventListener("change", onField);
  $("box-form").addEventListener("submit", (ev) => ev.preventDefault());
  window.addEventListener("beforeunload", (ev) => {
    if (Object.values(app.frames).some((f) => f.dirty)) { ev.preventDefault(); ev.returnValue = ""; }
  });
  await show(0);
}

document.addEventListener("DOMContentLoaded", start);
