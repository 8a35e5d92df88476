// The mocap-stream viewer page: one websocket, a Canvas 2D scatter with live trails, and the
// selected performer's speed and spectrum. No library, no build step, nothing from the internet.
// Every text that comes from the socket goes into the page through textContent or fillText.
"use strict";

const TRAIL_S = 8; // seconds of sender time a performer's trail shows
const BACKOFF_MIN_MS = 500;
const BACKOFF_MAX_MS = 10000;
const LIVE = "#ffffff";
const STALE = "#8a8f99";
const GRID = "#2c3038";
const AXIS = "#f4f4f4";

const state = {
  connected: false,
  paused: false,
  view: "clips", // "clips": whole-clip points (Fig. 2); "cloud": the clips' window clouds
  hello: null,
  streams: new Map(), // id -> {id, state, reason, newAtMs, last, trail: [{t_s, q_I, q_C}]}
  selected: null,
  spectrum: null,
  messages: 0,
  ignoredMessages: 0,
  reconnects: 0,
  bounds: null,
};

// What the browser tests read back: what the last frame drew.
const hook = {
  state,
  drawnReference: 0,
  drawnRegions: 0,
  drawnMarks: 0,
  markLabels: [], // the marks' labels: box {x, y, w, h} and point (px, py), CSS pixels
  plotBox: null, // the plot's inner box {left, right, top, bottom}, CSS pixels
  liveMarkers: {},
  frames: 0,
  listRenders: 0, // times the performer list was rebuilt
  trailTicks: [], // the marks drawn on the trails: {stream, label, t_s, x, y (CSS px), q_I, q_C}
  exportPng: () => exportPng(),
  sendMark: (label, stream) => sendMark(label, stream),
};
window.mocapViewer = hook;

const $ = (id) => document.getElementById(id);
let socket = null;
let backoffMs = BACKOFF_MIN_MS;
let dirty = true; // the canvases are redrawn at the next animation frame
let listDirty = true; // the performer list too: rebuilt once a frame, however many messages came

// ---------------------------------------------------------------- connection

function socketUrl() {
  const token = new URLSearchParams(location.search).get("token");
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  const query = token === null ? "" : "?token=" + encodeURIComponent(token);
  return scheme + "//" + location.host + "/ws" + query;
}

function connect() {
  if (state.hello === null) setConnection("connecting…", "");
  else setConnection("reconnecting…", "down"); // still showing the last server's figures
  socket = new WebSocket(socketUrl());
  socket.onopen = () => {
    state.connected = true;
    backoffMs = BACKOFF_MIN_MS;
    setConnection("connected", "up"); // "live" or "offline" once the hello says which
    if (state.paused) send({ type: "pause" });
    if (state.selected !== null) send({ type: "select", stream: state.selected });
  };
  socket.onmessage = (event) => {
    let message;
    try {
      message = JSON.parse(event.data);
    } catch (err) {
      state.ignoredMessages += 1;
      return;
    }
    state.messages += 1;
    receive(message);
    dirty = true;
  };
  socket.onclose = () => {
    const was = state.connected;
    state.connected = false;
    socket = null;
    const wait = backoffMs * (0.75 + 0.5 * Math.random());
    backoffMs = Math.min(backoffMs * 2, BACKOFF_MAX_MS);
    state.reconnects += was ? 1 : 0;
    setConnection("reconnecting in " + (wait / 1000).toFixed(1) + " s", "down");
    setTimeout(connect, wait);
    dirty = true;
    listDirty = true; // every card says at once that its figures are no longer live
  };
}

function send(message) {
  if (socket !== null && socket.readyState === WebSocket.OPEN) {
    socket.send(JSON.stringify(message));
  }
}

function setConnection(text, kind) {
  const badge = $("connection");
  badge.textContent = text;
  badge.className = "badge " + kind;
}

// ---------------------------------------------------------------- messages

function receive(message) {
  if (message.v !== 1) {
    state.ignoredMessages += 1;
    return;
  }
  if (message.type === "hello") onHello(message);
  else if (message.type === "point") onPoint(message);
  else if (message.type === "stream") onStream(message);
  else if (message.type === "spectrum") onSpectrum(message);
  else if (message.type === "mark") onMark(message);
  else if (message.type === "mark_refused") onMarkRefused(message);
  else state.ignoredMessages += 1;
}

function onHello(message) {
  const first = state.hello === null;
  state.hello = message;
  if (first && message.archive.has_clouds) state.view = "cloud"; // what live points compare with
  if (!message.archive.has_clouds) state.view = "clips";
  const known = new Set(message.streams.map((s) => s.stream));
  for (const id of [...state.streams.keys()]) if (!known.has(id)) state.streams.delete(id);
  for (const s of message.streams) if (s.state !== "busy") streamOf(s.stream, s.state, s.reason);
  busyFromHello(message.streams);
  state.bounds = null;
  if (message.config === null) setConnection("offline · no live source", "");
  else setConnection("live", "up");
  buildLegend();
  updateToggle();
  writeFooter();
  marksFromHello(message);
  listDirty = true;
}

function streamOf(id, status, reason) {
  let s = state.streams.get(id);
  if (s === undefined) {
    s = { id, state: "new", reason: "", newAtMs: performance.now(), last: null, trail: [] };
    state.streams.set(id, s);
    if (state.selected === null) select(id);
  }
  if (status !== undefined) {
    s.state = status;
    s.reason = reason;
  }
  return s;
}

function onPoint(p) {
  const s = streamOf(p.stream);
  if (s.state === "new" || s.state === "reset") s.state = "live";
  const newest = s.trail.length ? s.trail[s.trail.length - 1].t_s : -Infinity;
  if (p.t_s < newest) s.trail = []; // the sender's clock went back: it restarted
  if (p.q_I !== null && p.q_C !== null) s.trail.push({ t_s: p.t_s, q_I: p.q_I, q_C: p.q_C });
  timelineSpan(p.stream, p.t_s - (state.hello.config ? state.hello.config.window_s : 0), p.t_s);
  while (s.trail.length && s.trail[0].t_s < p.t_s - TRAIL_S) s.trail.shift();
  s.last = p;
  listDirty = true;
}

function onStream(m) {
  if (m.state === "busy") return onBusy(m);
  const s = streamOf(m.stream, m.state, m.reason);
  if (m.state === "reset" || m.state === "new") {
    marksOf.delete(m.stream); // its clock starts again: older marks no longer place
    s.trail = [];
    s.last = null;
    s.newAtMs = performance.now();
  }
  listDirty = true;
}

// ---------------------------------------------------------------- a busy computer

// Per source: why its frames were dropped by the system before they were read ("the computer is
// too busy: N frames dropped ..."). A source, not a performer: it has no card of its own.
const busy = new Map();
hook.busy = busy;

function busyFromHello(streams) {
  busy.clear();
  for (const s of streams) if (s.state === "busy") busy.set(s.stream, s.reason);
  renderBusy();
}

function onBusy(m) {
  busy.set(m.stream, m.reason);
  renderBusy();
}

function renderBusy() {
  const list = $("busy");
  list.replaceChildren();
  list.hidden = busy.size === 0;
  for (const [source, reason] of busy) list.append(el("li", "busy", source + ": " + reason));
}

function onSpectrum(m) {
  if (m.stream === state.selected) state.spectrum = m;
}

function select(id) {
  state.selected = id;
  state.spectrum = null;
  send({ type: "select", stream: id });
  listDirty = true;
  dirty = true;
}

// ---------------------------------------------------------------- side panel (DOM)

function el(tag, className, text) {
  const node = document.createElement(tag);
  if (className) node.className = className;
  if (text !== undefined) node.textContent = text;
  return node;
}

function fixed(value, digits) {
  return value === null || value === undefined ? "–" : Number(value).toFixed(digits);
}

function warmUp(s) {
  const config = state.hello ? state.hello.config : null;
  if (s.last !== null || config === null) return null;
  const needed = Math.max(config.window_s, config.height_s);
  const waited = (performance.now() - s.newAtMs) / 1000;
  return "warming up " + Math.min(waited, needed).toFixed(0) + " / " + needed.toFixed(0) + " s";
}

function renderStreams() {
  hook.listRenders += 1;
  const list = $("streams");
  list.replaceChildren();
  $("no-streams").hidden = state.streams.size > 0;
  $("spectrum-panel").hidden = state.selected === null; // nothing to plot until one is chosen
  const lost = !state.connected && state.hello !== null; // its last figures, no longer live
  for (const s of state.streams.values()) {
    const item = el("li");
    item.dataset.stream = s.id;
    item.tabIndex = 0;
    item.classList.toggle("selected", s.id === state.selected);
    item.classList.toggle("stale", s.state === "stale" || lost);
    item.onclick = () => select(s.id);
    item.onkeydown = (event) => {
      if (event.key === "Enter" || event.key === " ") select(s.id);
    };
    const head = el("div");
    head.append(el("span", "stream-name", s.id));
    const warming = warmUp(s);
    if (lost) head.append(el("span", "stream-state stale", "DISCONNECTED"));
    else if (s.state === "stale") head.append(el("span", "stream-state stale", "STALE"));
    else if (warming !== null) head.append(el("span", "stream-state warm", warming));
    // a null fill is unknown (another computer's engine does not send it): no warm-up shown
    else if (s.last !== null && s.last.fill !== null && s.last.fill < 1) head.append(el("span", "stream-state warm", "filling"));
    else if (s.last !== null) head.append(el("span", "stream-state live", "live"));
    item.append(head);
    const p = s.last;
    const where = p === null ? "no point yet" :
      "nearest " + p.nearest_category + " · distance " + fixed(p.distance, 2) +
      " · q_I " + fixed(p.q_I, 2) + " · q_C " + fixed(p.q_C, 2);
    item.append(el("div", "stream-where", where));
    if (lost) {
      item.append(el("div", "stream-health", "no connection to the server: the last point shown"));
    } else if (p !== null && p.fill === null) {
      item.append(el("div", "stream-health",
        "computed on another computer · latency " + fixed(p.latency_ms, 0) + " ms"));
    } else if (p !== null) {
      const drops = p.late + p.duplicate + p.dropped + p.invalid;
      item.append(el("div", "stream-health",
        fixed(p.input_hz, 1) + " Hz · fill " + fixed(100 * p.fill, 0) + " % · latency " +
        fixed(p.latency_ms, 0) + " ms · drops " + drops + " (late " + p.late + ", duplicate " +
        p.duplicate + ", dropped " + p.dropped + ", invalid " + p.invalid + ")"));
    }
    if (s.state === "stale" && s.reason) item.append(el("div", "stream-health", s.reason));
    item.append(cardTimeline(s.id));
    list.append(item);
  }
  refreshMarkStreams();
  $("spectrum-stream").textContent = state.selected === null ? "" : "· " + state.selected;
}

function buildLegend() {
  const legend = $("legend");
  legend.replaceChildren();
  for (const c of state.hello.archive.categories) {
    const item = el("li");
    const swatch = document.createElement("canvas");
    swatch.width = swatch.height = 36;
    const g = swatch.getContext("2d");
    g.fillStyle = c.colour;
    drawShape(g, c.shape, 18, 18, 13);
    item.append(swatch, el("span", "", c.name + " (" + c.n_clips + ")"));
    greyIfNoCloud(item, c);
    legend.append(item);
  }
  const marks = state.hello.archive.marks;
  if (marks.length) {
    const item = el("li");
    item.append(el("span", "", "◎ your clips"));
    legend.append(item);
  }
}

function writeFooter() {
  const h = state.hello;
  const archive = h.archive;
  let text = "archive " + archive.path.split("/").pop() + " · " + archive.clips.length + " clips";
  if (h.config !== null) {
    text += " · window " + h.config.window_s + " s, hop " + h.config.hop_s + " s, " +
      h.config.fs_hz + " Hz, k1 " + h.config.k1 + ", k2 " + h.config.k2;
  } else {
    text += " · no live source";
  }
  $("footer").textContent = text;
}

function updateToggle() {
  const button = $("view-toggle");
  const clouds = state.hello !== null && state.hello.archive.has_clouds;
  button.disabled = !clouds;
  button.textContent = state.view === "clips" ? "Showing: whole clips" : "Showing: window clouds";
  button.title = clouds ? "switch between whole-clip points (the paper's Fig. 2) and window clouds"
    : "this archive has no window clouds: whole-clip points only";
}

// ---------------------------------------------------------------- drawing helpers

function drawShape(g, shape, x, y, r) {
  g.beginPath();
  if (shape === "square") g.rect(x - r * 0.85, y - r * 0.85, r * 1.7, r * 1.7);
  else if (shape === "triangle") {
    g.moveTo(x, y - r);
    g.lineTo(x + r * 0.95, y + r * 0.75);
    g.lineTo(x - r * 0.95, y + r * 0.75);
    g.closePath();
  } else if (shape === "diamond") {
    g.moveTo(x, y - r);
    g.lineTo(x + r, y);
    g.lineTo(x, y + r);
    g.lineTo(x - r, y);
    g.closePath();
  } else g.arc(x, y, r, 0, 2 * Math.PI);
  g.fill();
}

function sizeCanvas(canvas) {
  const ratio = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(canvas.clientWidth * ratio));
  const h = Math.max(1, Math.round(canvas.clientHeight * ratio));
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w;
    canvas.height = h;
  }
  const g = canvas.getContext("2d");
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  return { g, w: w / ratio, h: h / ratio };
}

function niceTicks(lo, hi, count) {
  const raw = (hi - lo) / count;
  const power = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map((m) => m * power).find((s) => s >= raw);
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) ticks.push(v);
  return { ticks, step };
}

function tickLabel(v, step) {
  const digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  return v.toFixed(digits);
}

function referencePoints() {
  const clips = state.hello.archive.clips;
  if (state.view === "cloud") return clips.flatMap((c) => c.cloud.map((q) => [q[0], q[1], c]));
  return clips.map((c) => [c.q_I, c.q_C, c]);
}

function plotBounds() {
  if (state.bounds === null) {
    const xs = [], ys = [];
    for (const c of state.hello.archive.clips) {
      xs.push(c.q_I);
      ys.push(c.q_C);
      for (const q of c.cloud) {
        xs.push(q[0]);
        ys.push(q[1]);
      }
    }
    for (const m of state.hello.archive.marks) {
      xs.push(m.q_I);
      ys.push(m.q_C);
    }
    state.bounds = padded(Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys));
  }
  const b = state.bounds;
  let [x0, x1, y0, y1] = [b.x0, b.x1, b.y0, b.y1];
  for (const s of state.streams.values()) { // a live point never leaves the plot
    for (const q of s.trail) {
      x0 = Math.min(x0, q.q_I - 0.3); x1 = Math.max(x1, q.q_I + 0.3);
      y0 = Math.min(y0, q.q_C - 0.3); y1 = Math.max(y1, q.q_C + 0.3);
    }
  }
  return { x0, x1, y0, y1 };
}

function padded(x0, x1, y0, y1) {
  const px = Math.max((x1 - x0) * 0.06, 0.5), py = Math.max((y1 - y0) * 0.06, 0.5);
  return { x0: x0 - px, x1: x1 + px, y0: y0 - py, y1: y1 + py };
}

// ---------------------------------------------------------------- the scatter

function drawScatter(canvas) {
  const { g, w, h } = sizeCanvas(canvas);
  g.fillStyle = "#0b0c0f";
  g.fillRect(0, 0, w, h);
  hook.liveMarkers = {};
  if (state.hello === null) {
    g.fillStyle = AXIS;
    g.font = "22px system-ui, sans-serif";
    g.fillText("waiting for the server…", 24, 40);
    return;
  }
  const font = Math.max(14, Math.min(22, w / 40));
  const m = { left: font * 4, right: font, top: font, bottom: font * 3.4 };
  const b = plotBounds();
  const sx = (x) => m.left + ((x - b.x0) / (b.x1 - b.x0)) * (w - m.left - m.right);
  const sy = (y) => h - m.bottom - ((y - b.y0) / (b.y1 - b.y0)) * (h - m.top - m.bottom);
  drawAxes(g, w, h, m, b, sx, sy, font);
  g.save();
  g.beginPath();
  g.rect(m.left, m.top, w - m.left - m.right, h - m.top - m.bottom);
  g.clip();
  const colours = new Map(state.hello.archive.categories.map((c) => [c.name, c]));
  hook.drawnRegions = drawRegions(g, colours, sx, sy);
  hook.drawnReference = drawReference(g, colours, sx, sy);
  const box = { left: m.left + 4, right: w - m.right - 4, top: m.top + 4, bottom: h - m.bottom - 4 };
  hook.plotBox = box;
  hook.drawnMarks = drawMarks(g, sx, sy, font, box);
  drawLive(g, colours, sx, sy, font, m.left + 4, w - m.right - 4);
  hook.trailTicks = drawTrailMarks(g, sx, sy, font);
  g.restore();
}

function drawAxes(g, w, h, m, b, sx, sy, font) {
  g.font = font * 0.8 + "px system-ui, sans-serif";
  g.lineWidth = 1;
  const xt = niceTicks(b.x0, b.x1, 8), yt = niceTicks(b.y0, b.y1, 6);
  g.strokeStyle = GRID;
  g.fillStyle = AXIS;
  g.textAlign = "center";
  g.textBaseline = "top";
  for (const x of xt.ticks) {
    g.beginPath(); g.moveTo(sx(x), m.top); g.lineTo(sx(x), h - m.bottom); g.stroke();
    g.fillText(tickLabel(x, xt.step), sx(x), h - m.bottom + font * 0.35);
  }
  g.textAlign = "right";
  g.textBaseline = "middle";
  for (const y of yt.ticks) {
    g.beginPath(); g.moveTo(m.left, sy(y)); g.lineTo(w - m.right, sy(y)); g.stroke();
    g.fillText(tickLabel(y, yt.step), m.left - font * 0.4, sy(y));
  }
  g.strokeStyle = AXIS;
  g.lineWidth = 2;
  g.strokeRect(m.left, m.top, w - m.left - m.right, h - m.top - m.bottom);
  g.font = "600 " + font + "px system-ui, sans-serif";
  g.textAlign = "center";
  g.textBaseline = "bottom";
  g.fillText("motion intensity q_I", (m.left + w - m.right) / 2, h - font * 0.4);
  g.save();
  g.translate(font * 1.1, (m.top + h - m.bottom) / 2);
  g.rotate(-Math.PI / 2);
  g.textBaseline = "middle";
  g.fillText("motion complexity q_C", 0, 0);
  g.restore();
}

function drawRegions(g, colours, sx, sy) {
  const regions = state.hello.archive.regions[state.view] || {};
  let n = 0;
  g.lineWidth = 2.5;
  for (const [name, polygon] of Object.entries(regions)) {
    if (polygon.length < 3) continue;
    const colour = colours.get(name).colour;
    g.beginPath();
    polygon.forEach(([x, y], i) => (i ? g.lineTo(sx(x), sy(y)) : g.moveTo(sx(x), sy(y))));
    g.closePath();
    g.globalAlpha = 0.13;
    g.fillStyle = colour;
    g.fill();
    g.globalAlpha = 0.9;
    g.strokeStyle = colour;
    g.stroke();
    n += 1;
  }
  g.globalAlpha = 1;
  return n;
}

function drawReference(g, colours, sx, sy) {
  const points = referencePoints();
  const r = (state.view === "cloud" ? 3 : 7) * Math.min(1, Math.max(0.6, g.canvas.clientWidth / 800));
  g.globalAlpha = state.view === "cloud" ? 0.55 : 0.95;
  for (const [x, y, clip] of points) {
    const c = colours.get(clip.category);
    g.fillStyle = c.colour;
    drawShape(g, c.shape, sx(x), sy(y), r);
  }
  g.globalAlpha = 1;
  return points.length;
}

// What a clip's own mark compares with: its window median over the window clouds, its whole-clip
// point over the whole-clip points; never both.
const MARK_KIND = { cloud: "window median", clips: "whole clip" };

function drawMarks(g, sx, sy, font, box) {
  g.font = font * 0.8 + "px system-ui, sans-serif";
  g.textAlign = "left";
  g.textBaseline = "middle";
  const shown = state.hello.archive.marks.filter((mark) => mark.kind === MARK_KIND[state.view]);
  const placed = [];
  for (const mark of shown) {
    const x = sx(mark.q_I), y = sy(mark.q_C);
    g.lineWidth = 3;
    g.strokeStyle = LIVE;
    g.beginPath(); g.arc(x, y, 9, 0, 2 * Math.PI); g.stroke();
    g.beginPath(); g.arc(x, y, 3, 0, 2 * Math.PI); g.fillStyle = LIVE; g.fill();
    const text = mark.label.replace(/ \(windows\)$/, ""); // the view already says which
    placed.push(placeLabel(g, text, x, y, 14, font * 0.8, box, placed));
  }
  hook.markLabels = placed;
  for (const label of placed) {
    const ly = label.y + label.h / 2;
    if (Math.abs(ly - label.py) > label.h) { // moved off its point's line: a leader to it
      g.lineWidth = 1;
      g.strokeStyle = LIVE;
      g.beginPath();
      g.moveTo(label.px, label.py);
      g.lineTo(label.x < label.px ? label.x + label.w : label.x, ly);
      g.stroke();
    }
    outlinedText(g, label.text, label.x, ly);
  }
  return shown.length;
}

// A label's box beside its point (x, y), gap away: to the right, else to the left, else stacked
// a line higher or lower, the first place inside box that covers neither its marker nor a label
// placed before (else the one that overlaps least). A label wider than the box is shortened with an ellipsis.
function placeLabel(g, text, x, y, gap, h, box, placed) {
  while (text.length > 4 && g.measureText(text).width > box.right - box.left) {
    text = text.slice(0, -2) + "…";
  }
  const w = g.measureText(text).width;
  const point = { x: x - gap + 2, y: y - gap + 2, w: 2 * gap - 4, h: 2 * gap - 4 }; // its marker
  let best = null;
  for (let k = 0; k <= 40; k++) {
    const line = (k % 2 ? 1 : -1) * Math.ceil(k / 2) * (h + 2); // 0, +1, -1, +2, -2 lines
    for (const sx0 of [x + gap, x - gap - w]) {
      const lx = Math.min(Math.max(sx0, box.left), box.right - w);
      const ly = Math.min(Math.max(y - h / 2 + line, box.top), box.bottom - h);
      const overlap = [...placed, point].reduce((sum, p) => sum + overlapArea(lx, ly, w, h, p), 0);
      if (best === null || overlap < best.overlap) {
        best = { text, x: lx, y: ly, w, h, overlap, px: x, py: y };
      }
      if (overlap === 0) return best;
    }
  }
  return best;
}

function overlapArea(x, y, w, h, p) {
  const dx = Math.min(x + w, p.x + p.w) - Math.max(x, p.x);
  const dy = Math.min(y + h, p.y + p.h) - Math.max(y, p.y);
  return dx > 0 && dy > 0 ? dx * dy : 0;
}

function outlinedText(g, text, x, y) {
  g.lineWidth = 4;
  g.strokeStyle = "#000000";
  g.strokeText(text, x, y);
  g.fillStyle = LIVE;
  g.fillText(text, x, y);
}

function drawLive(g, colours, sx, sy, font, left, right) {
  for (const s of state.streams.values()) {
    if (!s.trail.length) continue;
    const stale = s.state === "stale" || !state.connected;
    const newest = s.trail[s.trail.length - 1];
    const near = s.last ? colours.get(s.last.nearest_category) : undefined;
    const colour = near ? near.colour : LIVE; // the trail takes its marker's colour
    g.lineWidth = 4;
    g.lineCap = "round";
    for (let i = 1; i < s.trail.length; i++) { // older segments fade out
      const a = s.trail[i - 1], q = s.trail[i];
      g.globalAlpha = Math.max(0.05, 1 - (newest.t_s - q.t_s) / TRAIL_S) * (stale ? 0.4 : 0.9);
      g.strokeStyle = stale ? STALE : colour;
      g.beginPath(); g.moveTo(sx(a.q_I), sy(a.q_C)); g.lineTo(sx(q.q_I), sy(q.q_C)); g.stroke();
    }
    g.globalAlpha = 1;
    const x = sx(newest.q_I), y = sy(newest.q_C);
    g.beginPath();
    g.arc(x, y, 13, 0, 2 * Math.PI);
    g.fillStyle = stale ? "#000000" : colour;
    g.fill();
    g.lineWidth = 4;
    g.setLineDash(stale ? [5, 4] : []);
    g.strokeStyle = stale ? STALE : LIVE;
    g.stroke();
    g.setLineDash([]);
    g.font = "700 " + font + "px system-ui, sans-serif";
    g.textAlign = "left";
    g.textBaseline = "middle";
    let label = s.id;
    if (!state.connected) label += " (disconnected)";
    else if (stale) label += " (stale)";
    else if (s.last) label += " · " + s.last.nearest_category + " " + fixed(s.last.distance, 2);
    // beside the marker where the label fits, else above it, kept inside the plot
    while (label.length > 4 && g.measureText(label).width > right - left) {
      label = label.slice(0, -2) + "…"; // an absurdly long name: shortened on the plot only
    }
    const width = g.measureText(label).width;
    let tx = x + 19, ty = y;
    if (tx + width > right) tx = x - 19 - width;
    if (tx < left) {
      tx = Math.min(Math.max(left, x - width / 2), right - width);
      ty = y - 13 - font;
    }
    g.textAlign = "left";
    outlinedText(g, label, tx, ty);
    hook.liveMarkers[s.id] = { x, y, q_I: newest.q_I, q_C: newest.q_C, stale, label, colour };
  }
}

// ---------------------------------------------------------------- speed and spectrum

function drawPlot(canvas, title, xLabel, series, opts) {
  const { g, w, h } = sizeCanvas(canvas);
  g.fillStyle = "#0b0c0f";
  g.fillRect(0, 0, w, h);
  const font = Math.max(12, Math.min(18, w / 28));
  const m = { left: font * 3.6, right: font * 0.8, top: font * 1.6, bottom: font * 2.6 };
  g.fillStyle = AXIS;
  g.font = "600 " + font + "px system-ui, sans-serif";
  g.textAlign = "left";
  g.textBaseline = "top";
  g.fillText(title, m.left, 2);
  if (series === null) {
    g.font = font * 0.9 + "px system-ui, sans-serif";
    g.fillStyle = "#b8bcc6";
    g.fillText(opts.note, m.left, m.top + font);
    return;
  }
  const tr = opts.log ? (v) => Math.log10(Math.max(v, opts.floor)) : (v) => v;
  let y0 = Infinity, y1 = -Infinity;
  for (const s of series) for (const v of s.y) { y0 = Math.min(y0, tr(v)); y1 = Math.max(y1, tr(v)); }
  if (!opts.log) y0 = Math.min(0, y0);
  if (!(y1 > y0)) y1 = y0 + 1;
  const [x0, x1] = opts.x;
  const sx = (x) => m.left + ((x - x0) / (x1 - x0)) * (w - m.left - m.right);
  const sy = (v) => h - m.bottom - ((tr(v) - y0) / (y1 - y0)) * (h - m.top - m.bottom);
  g.strokeStyle = AXIS;
  g.lineWidth = 1.5;
  g.strokeRect(m.left, m.top, w - m.left - m.right, h - m.top - m.bottom);
  g.font = font * 0.8 + "px system-ui, sans-serif";
  g.textAlign = "center";
  g.textBaseline = "top";
  const xt = niceTicks(x0, x1, 5);
  for (const x of xt.ticks) g.fillText(tickLabel(x, xt.step), sx(x), h - m.bottom + 3);
  g.fillText(xLabel, (m.left + w - m.right) / 2, h - font * 1.2);
  g.textAlign = "right";
  g.textBaseline = "middle";
  if (opts.log) {
    for (let e = Math.ceil(y0); e <= Math.floor(y1); e++) g.fillText("1e" + e, m.left - 4, sy(10 ** e));
  } else {
    const yt = niceTicks(y0, y1, 4);
    for (const v of yt.ticks) g.fillText(tickLabel(v, yt.step), m.left - 4, sy(v));
  }
  g.textAlign = "right";
  let legendX = w - m.right - 6;
  for (const s of series) {
    g.strokeStyle = s.colour;
    g.lineWidth = 2.5;
    g.setLineDash(s.dash || []);
    g.beginPath();
    s.x.forEach((x, i) => (i ? g.lineTo(sx(x), sy(s.y[i])) : g.moveTo(sx(x), sy(s.y[i]))));
    g.stroke();
    g.setLineDash([]);
    if (s.name) {
      g.fillStyle = s.colour;
      g.fillText(s.name, legendX, m.top + font * 0.7);
      legendX -= g.measureText(s.name).width + font;
    }
  }
}

function drawSpectrum() {
  const sp = state.spectrum;
  if (sp === null || sp.psd.length === 0) {
    // an empty spectrum: the stream's engine (on another computer) does not send it
    const note = sp === null ? "select a performer; waiting for its next window" :
      "computed on another computer, which sends only the point";
    drawPlot($("speed"), "speed over the window", "seconds", null, { note });
    drawPlot($("psd"), "power spectrum", "frequency, Hz", null, { note });
    return;
  }
  const t1 = sp.speed_t_s.length ? sp.speed_t_s[sp.speed_t_s.length - 1] : 1;
  drawPlot($("speed"), "speed over the window (body heights / s)", "seconds in the window",
    [{ x: sp.speed_t_s, y: sp.speed, colour: LIVE }], { x: [0, Math.max(t1, 1e-3)] });
  const peak = Math.max(...sp.psd, 1e-12);
  const weighted = sp.psd.map((p, i) => p * Math.pow(sp.freqs_hz[i], sp.k1));
  drawPlot($("psd"), "power spectrum (log scale)", "frequency, Hz", [
    { x: sp.freqs_hz, y: sp.psd, colour: LIVE, name: "P(f)" },
    { x: sp.freqs_hz, y: weighted, colour: "#ffd23f", dash: [7, 5], name: "P(f)·f^" + sp.k1 + " (q_I)" },
  ], { x: [0, sp.cutoff_hz], log: true, floor: peak * 1e-6 });
}

// ---------------------------------------------------------------- controls and export

function exportCanvas() {
  const scatter = $("scatter");
  const categories = state.hello ? state.hello.archive.categories : [];
  const rowH = 34, legendW = 330;
  const out = document.createElement("canvas");
  out.width = scatter.width + legendW;
  out.height = Math.max(scatter.height, 40 + rowH * categories.length);
  const g = out.getContext("2d");
  g.fillStyle = "#0b0c0f";
  g.fillRect(0, 0, out.width, out.height);
  g.drawImage(scatter, 0, 0);
  g.font = "22px system-ui, sans-serif";
  g.textBaseline = "middle";
  categories.forEach((c, i) => {
    const y = 30 + i * rowH;
    g.fillStyle = c.colour;
    drawShape(g, c.shape, scatter.width + 24, y, 10);
    g.fillStyle = LIVE;
    g.fillText(c.name, scatter.width + 44, y);
  });
  return out;
}

function exportPng() {
  return new Promise((resolve) => {
    exportCanvas().toBlob((blob) => {
      const link = document.createElement("a");
      link.href = URL.createObjectURL(blob);
      link.download = "mocap-stream-" + new Date().toISOString().replace(/[:.]/g, "-") + ".png";
      document.body.append(link);
      link.click();
      link.remove();
      setTimeout(() => URL.revokeObjectURL(link.href), 10000);
      resolve(blob.size);
    }, "image/png");
  });
}

function setupControls() {
  $("view-toggle").onclick = () => {
    state.view = state.view === "clips" ? "cloud" : "clips";
    updateToggle();
    dirty = true;
  };
  $("pause").onclick = () => {
    state.paused = !state.paused;
    send({ type: state.paused ? "pause" : "resume" });
    $("pause").textContent = state.paused ? "Resume" : "Pause";
    $("pause").setAttribute("aria-pressed", String(state.paused));
  };
  $("export").onclick = () => exportPng();
  setupMarkControl();
  window.addEventListener("resize", () => (dirty = true));
}

// ---------------------------------------------------------------- marks

const MARK = "#ffd23f";
const marksOf = new Map(); // stream id -> {marks: [{label, t_s}], lo, hi}: seconds of its clock
const usedLabels = []; // newest first, each once: the labels the page offers to pick

function markedStream(id) {
  let m = marksOf.get(id);
  if (m === undefined) {
    m = { marks: [], lo: Infinity, hi: -Infinity };
    marksOf.set(id, m);
  }
  return m;
}

function timelineSpan(id, lo, hi) {
  const m = markedStream(id);
  m.lo = Math.min(m.lo, lo);
  m.hi = Math.max(m.hi, hi);
}

function addMark(mark) {
  // a mark of all performers holds every performer's time: it ticks each of them
  for (const [id, t_s] of Object.entries(mark.times_s)) {
    markedStream(id).marks.push({ label: mark.label, t_s });
    timelineSpan(id, t_s, t_s);
    streamOf(id);
  }
  const at = usedLabels.indexOf(mark.label);
  if (at >= 0) usedLabels.splice(at, 1);
  usedLabels.unshift(mark.label);
  const list = $("mark-labels");
  list.replaceChildren(...usedLabels.map((label) => {
    const option = document.createElement("option");
    option.value = label;
    return option;
  }));
  listDirty = true;
}

function marksFromHello(message) {
  for (const m of marksOf.values()) m.marks = [];
  usedLabels.length = 0;
  for (const mark of message.marks || []) addMark(mark);
  const takes = message.takes_marks === true;
  for (const id of ["mark-label", "mark-stream", "mark-send"]) $(id).disabled = !takes;
  $("mark-panel").title = takes ? "" : "this viewer runs no live engine: nothing to mark";
}

function onMark(mark) {
  addMark(mark);
  const whom = mark.stream === null ? "every performer" : mark.stream;
  const times = Object.entries(mark.times_s).map(([id, t]) => id + " " + fixed(t, 1) + " s");
  const when = times.length ? ": " + times.join(", ") : "";
  markStatus("marked “" + mark.label + "” of " + whom + when, "");
}

function onMarkRefused(m) {
  markStatus("not marked: " + m.reason, "bad");
}

function markStatus(text, kind) {
  const status = $("mark-status");
  status.textContent = text;
  status.title = text; // all of it, where the header cuts it short
  status.className = kind;
}

function sendMark(label, stream) {
  if (!state.connected) markStatus("not marked: no connection to the server", "bad");
  else if (label.trim() === "") markStatus("type a label first", "bad");
  else {
    send({ type: "mark", label, stream });
    markStatus("marking “" + label.trim() + "”…", "");
    return true;
  }
  return false;
}

function setupMarkControl() {
  const go = () => {
    const stream = $("mark-stream").value;
    if (sendMark($("mark-label").value, stream === "" ? null : stream)) $("mark-label").value = "";
  };
  $("mark-send").onclick = go;
  $("mark-label").onkeydown = (event) => {
    if (event.key === "Enter") go();
  };
}

function refreshMarkStreams() {
  const select = $("mark-stream");
  const ids = [...state.streams.keys()];
  const shown = [...select.options].slice(1).map((o) => o.value);
  if (ids.join("\n") === shown.join("\n")) return; // keep the user's choice while it stands
  const chosen = select.value;
  const options = [new Option("all performers", "")];
  for (const id of ids) options.push(new Option(id, id));
  select.replaceChildren(...options);
  select.value = ids.includes(chosen) ? chosen : "";
}

function cardTimeline(id) {
  const m = marksOf.get(id);
  const line = el("div", "stream-timeline");
  if (m === undefined || !(m.hi > m.lo)) return line;
  const bar = el("div", "timeline-bar");
  bar.title = fixed(m.lo, 1) + " to " + fixed(m.hi, 1) + " s of " + id + "'s time";
  for (const mark of m.marks) {
    const tick = el("span", "timeline-tick");
    tick.style.left = (100 * (mark.t_s - m.lo) / (m.hi - m.lo)).toFixed(2) + "%";
    tick.title = mark.label + " · " + fixed(mark.t_s, 1) + " s";
    tick.dataset.label = mark.label;
    bar.append(tick);
  }
  line.append(bar);
  if (m.marks.length) {
    const labels = m.marks.slice(-6).map((k) => k.label + " " + fixed(k.t_s, 1) + " s");
    line.append(el("div", "timeline-labels", labels.join(" · ")));
  }
  return line;
}

function nearestIndex(trail, t_s) {
  let best = 0;
  for (let i = 1; i < trail.length; i++) {
    if (Math.abs(trail[i].t_s - t_s) < Math.abs(trail[best].t_s - t_s)) best = i;
  }
  return best;
}

function drawTrailMarks(g, sx, sy, font) {
  const drawn = [];
  const hop = state.hello.config ? state.hello.config.hop_s : 0;
  g.font = "600 " + Math.round(font * 0.75) + "px system-ui, sans-serif";
  g.textAlign = "left";
  g.textBaseline = "middle";
  for (const s of state.streams.values()) {
    const m = marksOf.get(s.id);
    if (m === undefined || s.trail.length === 0) continue;
    for (const mark of m.marks) {
      if (mark.t_s < s.trail[0].t_s - hop) continue; // its part of the trail has faded out
      const i = nearestIndex(s.trail, mark.t_s);
      const a = s.trail[Math.max(0, i - 1)], b = s.trail[Math.min(s.trail.length - 1, i + 1)];
      const x = sx(s.trail[i].q_I), y = sy(s.trail[i].q_C);
      let dx = sx(b.q_I) - sx(a.q_I), dy = sy(b.q_C) - sy(a.q_C);
      const length = Math.hypot(dx, dy);
      [dx, dy] = length > 0 ? [-dy / length, dx / length] : [0, 1]; // across the trail
      g.lineWidth = 4;
      g.strokeStyle = MARK;
      g.beginPath();
      g.moveTo(x - 12 * dx, y - 12 * dy);
      g.lineTo(x + 12 * dx, y + 12 * dy);
      g.stroke();
      outlinedText(g, mark.label, x + 16 * Math.abs(dx) + 6, y + 16 * dy);
      const { q_I, q_C } = s.trail[i];
      drawn.push({ stream: s.id, label: mark.label, t_s: mark.t_s, x, y, q_I, q_C });
    }
  }
  return drawn;
}

function greyIfNoCloud(item, category) {
  if (!category.no_cloud) return;
  item.classList.add("no-cloud");
  item.title = category.name + ": " + category.no_cloud + "; live points are never placed in it";
}

// ---------------------------------------------------------------- the frame loop

let lastTick = 0;
function frame(now) {
  if (now - lastTick > 500) { // warm-up counters tick without messages
    lastTick = now;
    if ([...state.streams.values()].some((s) => s.last === null)) listDirty = true;
    dirty = true;
  }
  if (listDirty) {
    renderStreams();
    listDirty = false;
  }
  if (dirty) {
    drawScatter($("scatter"));
    drawSpectrum();
    hook.frames += 1;
    dirty = false;
  }
  requestAnimationFrame(frame);
}

setupControls();
connect();
requestAnimationFrame(frame);
