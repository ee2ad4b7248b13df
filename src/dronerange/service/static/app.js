// The operator's map: streets and nodes from /map, colours from /coverage (live) or from
// a /history snapshot (the time slider), trips from /deliveries, counts from /stats.
// SVG units are metres (x east, y = -north), in lon/lat-derived local metres when the
// map has coordinates on Earth, so the scale bar is exact at every zoom. No external
// scripts, fonts or tiles. Streets are drawn as they run (the /map edges' shapes). Every
// drawn element carries data attributes (data-node-id, data-probability, data-reachable,
// data-frontier, data-tip, data-u, data-v, data-delivery-id) so tests and tools can read
// what is shown; a node's tooltip is HTML (#tooltip), on hover and on tap.
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";
const EARTH_RADIUS_M = 6371008.8;
const query = new URLSearchParams(location.search);
const POLL_MS = Math.max(100, Number(query.get("poll")) || 2000);
const EVERY = Number(query.get("every")) || null;  // snapshot step of the time slider
const RECENT_TRIPS = 10;
const NODE_PX = 5;       // node radius on screen, whatever the zoom

let token = sessionStorage.getItem("dronerange-token") || "";
let layout = null;       // the /map document
let view = null;         // the /view document (label, legend colours)
let colours = {};        // legend key -> colour
let position = null;     // node id -> [x, y] in SVG units (metres)
let home = null;         // the whole map's view box [x, y, w, h]
let box = null;          // the current view box
let live = null;         // the latest /coverage answer
let frames = [];         // /history snapshots
let lastStatsKey = null; // refresh coverage and trips when this changes
let requestSerial = 0;   // ignore answers older than the latest request
let historySerial = 0;
let bases = [];          // the /bases rows: every base sharing the log (starred)
let shownBase = null;    // the base whose coverage is shown (null: this base)
const STAR = "M0,-1 L0.2245,-0.309 L0.9511,-0.309 L0.3633,0.118 L0.5878,0.809 L0,0.382 " +
  "L-0.5878,0.809 L-0.3633,0.118 L-0.9511,-0.309 L-0.2245,-0.309 Z";  // unit 5-point star
const STAR_PX = 11;      // star radius on screen

const $ = (id) => document.getElementById(id);

class Unauthorised extends Error {}

async function api(path) {
  const headers = token ? { Authorization: "Bearer " + token } : {};
  const response = await fetch(path, { headers });
  if (response.status === 401) throw new Unauthorised("this base needs a token to read");
  if (!response.ok) {
    let detail = response.statusText;
    try { detail = (await response.json()).detail || detail; } catch (_) { /* keep text */ }
    const err = new Error(`${path}: ${response.status} ${detail}`);
    err.status = response.status;
    err.retryAfter = Number(response.headers.get("Retry-After") || 1);
    throw err;
  }
  return response.json();
}

function element(name, attrs) {
  const el = document.createElementNS(SVG_NS, name);
  for (const [key, value] of Object.entries(attrs)) el.setAttribute(key, String(value));
  return el;
}

function configuration() {
  return {
    payload_kg: Number($("payload").value),
    wind_speed: Number($("wind-speed").value),
    wind_direction_deg: Number($("wind-dir").value),
  };
}

function configKey(c) {
  return `${c.payload_kg},${c.wind_speed},${c.wind_direction_deg}`;
}

function configQuery(c) {
  return `payload_kg=${c.payload_kg}&wind_speed=${c.wind_speed}` +
    `&wind_direction_deg=${c.wind_direction_deg}&phi=${$("phi").value}`;
}

// --- geometry: positions, view box, zoom and pan, scale bar -------------------------------

// Node positions in SVG units and the map from a point of the document (node or street
// shape) to them: lon/lat -> local metres around the nodes' centroid on Earth, else x/y.
function positions(doc) {
  const geographic = doc.nodes.every((n) => Number.isFinite(n.lon) && Number.isFinite(n.lat));
  if (!geographic) {
    const flat = ([x, y]) => [x, -y];
    return [new Map(doc.nodes.map((n) => [n.id, flat([n.x, n.y])])), "metres", flat, "shape"];
  }
  const lat0 = doc.nodes.reduce((s, n) => s + n.lat, 0) / doc.nodes.length;
  const lon0 = doc.nodes.reduce((s, n) => s + n.lon, 0) / doc.nodes.length;
  const k = (Math.PI / 180) * EARTH_RADIUS_M;
  const cos0 = Math.cos(lat0 * Math.PI / 180);
  const project = ([lon, lat]) => [(lon - lon0) * k * cos0, -(lat - lat0) * k];
  return [new Map(doc.nodes.map((n) => [n.id, project([n.lon, n.lat])])), "lonlat", project,
    "shape_lonlat"];
}

function setBox(b) {
  box = b;
  $("map").setAttribute("viewBox", b.join(" "));
  const px = pixelsPerUnit();
  for (const circle of $("nodes").children) {
    const scale = circle.classList.contains("base") ? 1.8 : 1;
    circle.setAttribute("r", String((NODE_PX * scale) / px));
  }
  for (const star of $("bases").children) {
    star.setAttribute("transform", `translate(${star.dataset.x},${star.dataset.y}) ` +
      `scale(${STAR_PX / px})`);
  }
  drawScaleBar(px);
}

function pixelsPerUnit() {
  const svg = $("map");
  const w = svg.clientWidth || 1000, h = svg.clientHeight || 1000;
  return Math.min(w / box[2], h / box[3]);
}

function niceLength(metres) {
  const exponent = Math.pow(10, Math.floor(Math.log10(Math.max(metres, 1e-9))));
  for (const step of [1, 2, 2.5, 5, 10]) {
    if (step * exponent >= metres) return step * exponent;
  }
  return 10 * exponent;
}

function drawScaleBar(px) {
  const metres = niceLength(110 / px);  // about 110 px on screen
  const width = metres * px;
  $("scale-bar").style.width = `${width}px`;
  $("scale-label").textContent = metres >= 1000 ? `${metres / 1000} km` : `${metres} m`;
  Object.assign($("scale").dataset, { metres: String(metres), pixels: String(width) });
}

function zoom(factor, cx, cy) {
  const [x, y, w, h] = box;
  const fx = cx === undefined ? 0.5 : (cx - x) / w;
  const fy = cy === undefined ? 0.5 : (cy - y) / h;
  const nw = Math.min(Math.max(w * factor, home[2] / 200), home[2] * 4);
  const nh = nw * (h / w);
  const px = x + fx * w, py = y + fy * h;
  setBox([px - fx * nw, py - fy * nh, nw, nh]);
}

function svgPoint(event) {
  const svg = $("map");
  const ctm = svg.getScreenCTM();
  if (!ctm) return [undefined, undefined];
  const p = new DOMPoint(event.clientX, event.clientY).matrixTransform(ctm.inverse());
  return [p.x, p.y];
}

function bindZoomAndPan() {
  const svg = $("map");
  svg.addEventListener("wheel", (event) => {
    event.preventDefault();
    const [cx, cy] = svgPoint(event);
    zoom(event.deltaY < 0 ? 1 / 1.25 : 1.25, cx, cy);
  }, { passive: false });
  let drag = null;
  svg.addEventListener("pointerdown", (event) => {
    drag = { x: event.clientX, y: event.clientY, box: [...box], px: pixelsPerUnit() };
    svg.setPointerCapture(event.pointerId);
    svg.classList.add("dragging");
  });
  svg.addEventListener("pointermove", (event) => {
    if (!drag) return;
    const dx = (event.clientX - drag.x) / drag.px, dy = (event.clientY - drag.y) / drag.px;
    setBox([drag.box[0] - dx, drag.box[1] - dy, drag.box[2], drag.box[3]]);
  });
  const end = () => { drag = null; svg.classList.remove("dragging"); };
  svg.addEventListener("pointerup", (event) => {
    if (drag && event.pointerType === "touch") tapped(event, drag);
    end();
  });
  svg.addEventListener("pointercancel", end);
  svg.addEventListener("keydown", (event) => {  // keyboard: + / - zoom, arrows pan, 0 resets
    const step = { ArrowLeft: [-0.1, 0], ArrowRight: [0.1, 0], ArrowUp: [0, -0.1],
                   ArrowDown: [0, 0.1] }[event.key];
    if (step) setBox([box[0] + step[0] * box[2], box[1] + step[1] * box[3], box[2], box[3]]);
    else if (event.key === "+" || event.key === "=") zoom(1 / 1.5);
    else if (event.key === "-") zoom(1.5);
    else if (event.key === "0") setBox([...home]);
    else return;
    event.preventDefault();
  });
  $("zoom-in").addEventListener("click", () => zoom(1 / 1.5));
  $("zoom-out").addEventListener("click", () => zoom(1.5));
  $("zoom-reset").addEventListener("click", () => setBox([...home]));
  window.addEventListener("resize", () => { if (box) setBox(box); });
}

// --- drawing -------------------------------------------------------------------------------

function drawLegend() {
  const list = $("legend");
  list.replaceChildren();
  for (const entry of view.legend) {
    const item = document.createElement("li");
    const swatch = document.createElement("span");
    swatch.className = "swatch";
    if (entry.key === "frontier") {
      swatch.classList.add("ring");
      swatch.style.borderColor = entry.colour;
    } else {
      if (entry.key.includes("street") || entry.key.startsWith("trip")) {
        swatch.classList.add("line");
      }
      swatch.style.background = entry.colour;
    }
    item.dataset.key = entry.key;
    item.dataset.colour = entry.colour;
    item.append(swatch, document.createTextNode(entry.label));
    list.appendChild(item);
  }
}

function drawMap(doc) {
  layout = doc;
  if (!$("map").dataset.phi) {  // start at the service's own threshold
    $("phi").value = String(doc.phi);
    $("phi-value").textContent = $("phi").value;
  }
  const [where, frame, project, shapeKey] = positions(doc);
  position = where;
  const edges = $("edges"), nodes = $("nodes");
  edges.replaceChildren();
  nodes.replaceChildren();
  const seen = new Set();
  for (const e of doc.edges) {  // one street per road segment, whichever way it is flown
    const u = Math.min(e.u, e.v), v = Math.max(e.u, e.v);
    if (seen.has(`${u},${v}`)) continue;
    seen.add(`${u},${v}`);
    // Drawn as the street runs: through its shape's points, from e.u to e.v.
    const inner = (e[shapeKey] || []).map(project);
    const line = [position.get(e.u), ...inner, position.get(e.v)];
    edges.appendChild(element("polyline", { class: "street",
      points: line.map((p) => p.join(",")).join(" "), stroke: colours.street,
      "data-u": u, "data-v": v, "data-points": line.length }));
  }
  for (const n of doc.nodes) {
    const [cx, cy] = position.get(n.id);
    const isBase = n.id === doc.base;
    nodes.appendChild(element("circle", { class: isBase ? "node base" : "node", cx, cy, r: 1,
      "data-node-id": n.id, "data-base": isBase,
      fill: isBase ? colours.base : colours.unreachable }));
  }
  const xs = [...position.values()].map((p) => p[0]);
  const ys = [...position.values()].map((p) => p[1]);
  const minX = Math.min(...xs), maxX = Math.max(...xs);
  const minY = Math.min(...ys), maxY = Math.max(...ys);
  const pad = 0.05 * Math.max(maxX - minX, maxY - minY, 1);
  home = [minX - pad, minY - pad, maxX - minX + 2 * pad, maxY - minY + 2 * pad];
  const svg = $("map");
  svg.dataset.nodes = String(doc.nodes.length);
  svg.dataset.streets = String(seen.size);
  svg.dataset.frame = frame;
  setBox([...home]);
  const label = doc.budget_source === "demo" ? "demo value" : "set by the operator";
  // The header counts what the map draws: nodes and streets (a street flown both ways is
  // one line, two edges).
  $("map-name").textContent = `${view.label} · ${doc.nodes.length} nodes, ` +
    `${seen.size} streets · budget ${Math.round(doc.budget_j).toLocaleString("en")} J ` +
    `(${label}) · ${doc.strategy} / ${doc.belief}, phi = ${doc.phi}`;
}

function drawBases() {
  const group = $("bases");
  group.replaceChildren();
  for (const b of bases) {
    const [x, y] = position.get(b.node);
    const tip = `base ${b.name} at node ${b.node}` + (b.this ? " (this server)" : "") +
      (b.alive ? "" : ` · not seen for ${Math.round(b.last_seen_s)} s`);
    // The star lets the pointer through to its node, whose tooltip names the base.
    group.appendChild(element("path", { class: b.this ? "base-star this" : "base-star",
      d: STAR, fill: colours.base, "data-base-name": b.name, "data-node-id": b.node,
      "data-alive": b.alive, "data-x": x, "data-y": y, "data-tip": tip, "aria-label": tip }));
  }
  const select = $("base");
  const chosen = shownBase || (bases.find((b) => b.this) || {}).name;
  select.replaceChildren(...bases.map((b) => {
    const option = document.createElement("option");
    option.value = b.name;
    option.textContent = `${b.name} (node ${b.node})`;
    option.selected = b.name === chosen;
    return option;
  }));
  $("map").dataset.bases = String(bases.length);
  setBox(box);
}

async function refreshBases() {
  bases = (await api("/bases")).bases;
  drawBases();
}

function shownNode(cov) {
  return cov.base === undefined ? layout.base : cov.base;
}

function paint(cov, energies) {
  const reachable = new Set(cov.reachable), frontier = new Set(cov.frontier);
  const baseNode = shownNode(cov);
  for (const circle of $("nodes").children) {
    const id = Number(circle.dataset.nodeId);
    const p = cov.probability[id];
    const isBase = id === baseNode;
    const inside = reachable.has(id);
    circle.setAttribute("fill", isBase ? colours.base
      : inside ? colours.reachable : colours.unreachable);
    circle.dataset.probability = String(p);
    circle.dataset.reachable = String(inside);
    circle.dataset.frontier = String(frontier.has(id));
    circle.classList.toggle("frontier", frontier.has(id) && !isBase);
    const energy = energies ? ` · predicted trip ${Math.round(energies[id])} J` : "";
    const star = bases.find((b) => b.node === id);
    const tip = `node ${id}: P = ${p.toFixed(3)}${energy} · ` +
      (isBase ? "base" : inside ? `reachable (P ≥ ${cov.phi})` : "not reachable") +
      (frontier.has(id) && !isBase ? " · frontier" : "") +
      (star ? ` · base ${star.name}${star.this ? " (this server)" : ""}` : "");
    circle.dataset.tip = tip;
    circle.setAttribute("aria-label", tip);
  }
  if (shownTip !== null) showTip(shownTip);  // an open tooltip follows the new colours
  for (const line of $("edges").children) {
    const u = Number(line.dataset.u), v = Number(line.dataset.v);
    const covered = (reachable.has(u) || u === baseNode) &&
                    (reachable.has(v) || v === baseNode);
    line.setAttribute("stroke", covered ? colours.reachable_street : colours.street);
  }
}

function showLive() {
  if (!live) return;
  paint(live, live.expected_energy_j);
  const svg = $("map");
  svg.dataset.coverageKey = live.key;
  svg.dataset.phi = String(live.phi);
  svg.dataset.measurements = String(live.measurements);
  svg.dataset.shown = "live";
  svg.dataset.shownBase = live.base_name || (bases.find((b) => b.this) || {}).name || "";
  $("coverage-summary").textContent = `${live.reachable.length} of ` +
    `${layout.nodes.length - 1} destinations reachable with P ≥ ${live.phi}; ` +
    `${live.frontier.length} on the frontier; ${live.measurements} measurements`;
}

function showFrame(index) {
  const frame = frames[index];
  paint(frame, null);
  const svg = $("map");
  svg.dataset.shown = String(index);
  svg.dataset.frameReports = String(frame.reports);
  $("coverage-summary").textContent = `after ${frame.reports} reports: ` +
    `${frame.reachable.length} of ${layout.nodes.length - 1} destinations reachable; ` +
    `${frame.frontier.length} on the frontier; ${frame.measurements} measurements`;
}

function timeChanged() {
  const input = $("time");
  const index = Number(input.value);
  // The snapshots are this base's; another base's coverage is shown live.
  const isLive = shownBase !== null || frames.length === 0 || index >= frames.length - 1;
  $("time-value").textContent = isLive ? "live"
    : `after ${frames[index].reports} reports`;
  if (isLive) showLive(); else showFrame(index);
}

// --- tooltips: HTML, shown on hover (mouse, pen) and on tap (touch) ------------------------

let shownTip = null;     // the circle whose tooltip is open

function showTip(circle, clientX, clientY) {
  const tip = $("tooltip");
  const [head, ...rest] = (circle.dataset.tip || `node ${circle.dataset.nodeId}`).split(" · ");
  const title = document.createElement("strong");
  title.textContent = head;
  const lines = rest.map((text) => {
    const line = document.createElement("div");
    line.textContent = text;
    return line;
  });
  tip.replaceChildren(title, ...lines);
  tip.dataset.nodeId = circle.dataset.nodeId;
  if (clientX !== undefined) {  // beside the pointer, kept inside the map
    const wrap = $("map-wrap").getBoundingClientRect();
    tip.style.left = `${Math.min(clientX - wrap.left + 12, wrap.width - 220)}px`;
    tip.style.top = `${Math.max(clientY - wrap.top - 12, 0)}px`;
  }
  tip.hidden = false;
  shownTip = circle;
}

function hideTip() {
  $("tooltip").hidden = true;
  shownTip = null;
}

function nodeAt(clientX, clientY) {
  const hit = document.elementFromPoint(clientX, clientY);
  return hit && hit.classList && hit.classList.contains("node") ? hit : null;
}

function bindTooltips() {
  const group = $("nodes");
  group.addEventListener("pointerover", (event) => {
    if (event.pointerType !== "touch" && event.target.classList.contains("node")) {
      showTip(event.target, event.clientX, event.clientY);
    }
  });
  group.addEventListener("pointerout", (event) => {
    if (event.pointerType !== "touch" && event.target === shownTip) hideTip();
  });
  document.addEventListener("keydown", (event) => { if (event.key === "Escape") hideTip(); });
}

// A tap (a pointer that went down and up without dragging) opens the node under it, or
// closes the tooltip when it hit no node.
function tapped(event, start) {
  if (Math.hypot(event.clientX - start.x, event.clientY - start.y) > 6) return;
  const circle = nodeAt(event.clientX, event.clientY);
  if (circle) showTip(circle, event.clientX, event.clientY); else hideTip();
}

function drawTrips(deliveries) {
  const group = $("trips");
  group.replaceChildren();
  for (const d of deliveries) {
    if (!d.accepted || !d.trip || !d.telemetry) continue;
    const nodes = [...d.trip.outbound_nodes, ...d.trip.return_nodes.slice(1)];
    const points = nodes.map((id) => position.get(id).join(",")).join(" ");
    group.appendChild(element("polyline", {
      class: d.telemetry.success ? "trip ok" : "trip fail", points,
      stroke: d.telemetry.success ? colours.trip_ok : colours.trip_fail,
      "data-delivery-id": d.id, "data-success": d.telemetry.success,
      "data-trip-kind": d.trip_kind }));
  }
  $("map").dataset.trips = String(group.children.length);
}

function drawWind() {
  const c = configuration();
  const panel = $("wind");
  panel.hidden = c.wind_speed <= 0;
  // The arrow points where the wind blows to: from + 180 degrees, clockwise from north.
  const toward = (c.wind_direction_deg + 180) % 360;
  $("wind-arrow").setAttribute("transform", `rotate(${toward})`);
  panel.dataset.towardDeg = String(toward);
  $("wind-label").textContent = `${c.wind_speed} m/s from ${c.wind_direction_deg}°`;
}

// --- data ----------------------------------------------------------------------------------

async function refreshCoverage() {
  const c = configuration();
  const key = configKey(c);
  const serial = ++requestSerial;
  const which = shownBase === null ? "" : `&base=${encodeURIComponent(shownBase)}`;
  const cov = await api(`/coverage?${configQuery(c)}${which}`);
  if (serial !== requestSerial) return;
  live = { ...cov, key };
  if (frames.length === 0 || Number($("time").value) >= frames.length - 1) showLive();
}

async function refreshHistory() {
  const c = configuration();
  const serial = ++historySerial;
  const every = EVERY ? `&every=${EVERY}` : "";
  let doc;
  try {
    doc = await api(`/history?${configQuery(c)}${every}`);
  } catch (err) {
    if (err.status !== 429) throw err;
    // Histories are rate-limited: ask again later, unless a newer request came since.
    setTimeout(() => { if (serial === historySerial) refreshHistory().catch(report); },
               1000 * err.retryAfter);
    return;
  }
  if (serial !== historySerial) return;
  const input = $("time");
  const wasLive = frames.length === 0 || Number(input.value) >= frames.length - 1;
  frames = doc.frames;
  input.max = String(Math.max(frames.length - 1, 0));
  if (wasLive) input.value = input.max;
  $("map").dataset.frames = String(frames.length);
  $("map").dataset.every = String(doc.every);
  timeChanged();
}

async function refreshTrips() {
  drawTrips(await api(`/deliveries?limit=${RECENT_TRIPS}`));
}

function showStats(s) {
  $("stats").textContent = `${s.deliveries} deliveries · ${s.measurements} measurements · ` +
    `acceptance ${(100 * s.acceptance_rate).toFixed(1)}% · success ` +
    `${(100 * s.success_rate).toFixed(1)}% · delivery ${(100 * s.delivery_rate).toFixed(1)}%`;
  $("stats").dataset.deliveries = String(s.deliveries);
  $("stats").dataset.measurements = String(s.measurements);
}

function showOverdue(fleet) {
  const late = fleet.flights.filter((f) => f.overdue);
  const el = $("overdue");
  el.hidden = late.length === 0;
  el.dataset.overdue = String(late.length);
  el.textContent = late.length === 0 ? "" : "overdue: " + late.map((f) =>
    `delivery ${f.delivery_id}` + (f.drone_id === null ? "" : ` (drone ${f.drone_id})`) +
    ` since ${f.deadline}`).join(", ");
}

async function poll() {
  try {
    const s = await api("/stats");
    showStats(s);
    showOverdue(await api("/fleet"));
    const key = `${s.deliveries}/${s.reported}`;
    if (key !== lastStatsKey) {
      lastStatsKey = key;
      await Promise.all([refreshCoverage(), refreshTrips(), refreshHistory(),
                         refreshBases()]);
    }
    $("error").textContent = "";
  } catch (err) {
    report(err);
  } finally {
    setTimeout(poll, POLL_MS);
  }
}

function report(err) {
  if (err instanceof Unauthorised) {
    $("token-form").hidden = false;
  }
  $("error").textContent = String(err.message || err);
}

function bindSliders() {
  for (const [id, out] of [["payload", "payload-value"], ["wind-speed", "wind-speed-value"],
                           ["wind-dir", "wind-dir-value"], ["phi", "phi-value"]]) {
    const input = $(id);
    $(out).textContent = input.value;
    input.addEventListener("input", () => {
      $(out).textContent = input.value;
      drawWind();
      if (!layout) return;
      Promise.all([refreshCoverage(), refreshHistory()]).catch(report);
    });
  }
  $("time").addEventListener("input", () => { if (layout) timeChanged(); });
  $("base").addEventListener("change", () => {
    const name = $("base").value;
    shownBase = (bases.find((b) => b.name === name) || {}).this ? null : name;
    if (layout) refreshCoverage().catch(report);
  });
}

async function start() {
  try {
    view = await api("/view");
    colours = Object.fromEntries(view.legend.map((e) => [e.key, e.colour]));
    $("attribution").hidden = !view.lonlat;  // OSM data: the ODbL asks for the credit
    drawLegend();
    drawMap(await api("/map"));
    await refreshBases();
    $("token-form").hidden = true;
    poll();
  } catch (err) {
    report(err);
  }
}

$("token-form").addEventListener("submit", (event) => {
  event.preventDefault();
  token = $("token-input").value.trim();
  sessionStorage.setItem("dronerange-token", token);
  start();
});

bindSliders();
bindZoomAndPan();
bindTooltips();
drawWind();
start();
