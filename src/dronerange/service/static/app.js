// The coverage page: draws /map as SVG, colours nodes by /coverage, polls /stats.
// No external scripts, fonts or tiles. Every drawn element carries data attributes
// (data-node-id, data-probability, data-reachable, data-frontier, data-edge-id,
// data-delivery-id) so tests and tools can read what is shown.
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";
const query = new URLSearchParams(location.search);
const POLL_MS = Math.max(100, Number(query.get("poll")) || 2000);
const RECENT_TRIPS = 10;

let token = sessionStorage.getItem("dronerange-token") || "";
let layout = null;       // the /map document
let position = null;     // node id -> [x, y] in SVG units
let lastStatsKey = null; // refresh coverage and trips when this changes
let requestSerial = 0;   // ignore coverage answers older than the latest request

const $ = (id) => document.getElementById(id);

class Unauthorised extends Error {}

async function api(path) {
  const headers = token ? { Authorization: "Bearer " + token } : {};
  const response = await fetch(path, { headers });
  if (response.status === 401) throw new Unauthorised("this base needs a token to read");
  if (!response.ok) {
    let detail = response.statusText;
    try { detail = (await response.json()).detail || detail; } catch (_) { /* keep text */ }
    throw new Error(`${path}: ${response.status} ${detail}`);
  }
  return response.json();
}

function colour(p) {
  const hue = Math.round(120 * Math.min(1, Math.max(0, p)));
  return `hsl(${hue}, 70%, 40%)`;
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

function drawMap(doc) {
  layout = doc;
  if (!$("map").dataset.phi) {  // start at the service's own threshold
    $("phi").value = String(doc.phi);
    $("phi-value").textContent = $("phi").value;
  }
  const xs = doc.nodes.map((n) => n.x);
  const ys = doc.nodes.map((n) => n.y);
  const minX = Math.min(...xs), maxX = Math.max(...xs);
  const minY = Math.min(...ys), maxY = Math.max(...ys);
  const span = Math.max(maxX - minX, maxY - minY, 1);
  const margin = 30, scale = (1000 - 2 * margin) / span;
  position = new Map(doc.nodes.map((n) => [n.id,
    [margin + (n.x - minX) * scale, 1000 - margin - (n.y - minY) * scale]])); // north up
  const edges = $("edges"), nodes = $("nodes");
  edges.replaceChildren();
  nodes.replaceChildren();
  for (const e of doc.edges) {
    const [x1, y1] = position.get(e.u), [x2, y2] = position.get(e.v);
    edges.appendChild(element("line", { class: "edge", x1, y1, x2, y2,
      "data-edge-id": e.id, "data-u": e.u, "data-v": e.v }));
  }
  const radius = Math.min(9, Math.max(2, 7 * Math.sqrt(200 / doc.nodes.length)));
  nodes.style.setProperty("--ring", `${Math.max(1, radius * 0.45)}px`);
  for (const n of doc.nodes) {
    const [cx, cy] = position.get(n.id);
    const isBase = n.id === doc.base;
    const circle = element("circle", { class: isBase ? "node base" : "node", cx, cy,
      r: isBase ? radius * 1.8 : radius, "data-node-id": n.id, "data-base": isBase,
      fill: "#999" });
    circle.appendChild(element("title", {}));
    nodes.appendChild(circle);
  }
  $("map").dataset.nodes = String(doc.nodes.length);
  const label = doc.budget_source === "demo" ? "demo value" : "set by the operator";
  $("map-name").textContent = `${doc.map} · ${doc.nodes.length} nodes, ${doc.edges.length} ` +
    `edges · budget ${Math.round(doc.budget_j)} J (${label}) · ${doc.strategy} / ` +
    `${doc.belief}, phi = ${doc.phi}`;
}

function applyCoverage(cov, key) {
  const reachable = new Set(cov.reachable), frontier = new Set(cov.frontier);
  for (const circle of $("nodes").children) {
    const id = Number(circle.dataset.nodeId);
    const p = cov.probability[id];
    circle.setAttribute("fill", colour(p));
    circle.dataset.probability = String(p);
    circle.dataset.reachable = String(reachable.has(id));
    circle.dataset.frontier = String(frontier.has(id));
    circle.classList.toggle("frontier", frontier.has(id) && id !== cov.base);
    circle.firstChild.textContent = `node ${id}: P = ${p.toFixed(3)}` +
      (id === cov.base ? " (base)" : frontier.has(id) ? " (frontier)" : "");
  }
  const svg = $("map");
  svg.dataset.coverageKey = key;
  svg.dataset.phi = String(cov.phi);
  svg.dataset.measurements = String(cov.measurements);
  $("coverage-summary").textContent = `${cov.reachable.length} of ${layout.nodes.length - 1} ` +
    `destinations reachable with P ≥ ${cov.phi}; ${cov.frontier.length} on the frontier; ` +
    `${cov.measurements} measurements`;
}

function drawTrips(deliveries) {
  const group = $("trips");
  group.replaceChildren();
  for (const d of deliveries) {
    if (!d.accepted || !d.trip || !d.telemetry) continue;
    const nodes = [...d.trip.outbound_nodes, ...d.trip.return_nodes.slice(1)];
    const points = nodes.map((id) => position.get(id).join(",")).join(" ");
    group.appendChild(element("polyline", { class: d.telemetry.success ? "trip ok" : "trip fail",
      points, "data-delivery-id": d.id, "data-success": d.telemetry.success,
      "data-trip-kind": d.trip_kind }));
  }
  $("map").dataset.trips = String(group.children.length);
}

async function refreshCoverage() {
  const c = configuration();
  const key = configKey(c);
  const serial = ++requestSerial;
  const phi = $("phi").value;
  const cov = await api(`/coverage?payload_kg=${c.payload_kg}&wind_speed=${c.wind_speed}` +
                        `&wind_direction_deg=${c.wind_direction_deg}&phi=${phi}`);
  if (serial === requestSerial) applyCoverage(cov, key);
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

async function poll() {
  try {
    const s = await api("/stats");
    showStats(s);
    const key = `${s.deliveries}/${s.reported}`;
    if (key !== lastStatsKey) {
      lastStatsKey = key;
      await Promise.all([refreshCoverage(), refreshTrips()]);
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
      refreshCoverage().catch(report);
    });
  }
}

async function start() {
  try {
    drawMap(await api("/map"));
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
start();
