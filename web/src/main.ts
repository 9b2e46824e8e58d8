// The Sonomap viewer: the occupancy grid, one layer of a site's map as a
// colour map, the sources with their directivity roses, the robots live,
// the sessions and what changed between two of them.
//
// Live state comes over /ws/viewer (channel.ts): a snapshot, then deltas.
// Sessions, one session's sources and changes come from REST (api.ts).
import "leaflet/dist/leaflet.css";
import "./style.css";
import * as L from "leaflet";
import { api, HttpError, type RestSource, type Session, type Change } from "./api.js";
import { canvasOverlay } from "./canvasOverlay.js";
import { LiveChannel, type ChannelState } from "./channel.js";
import { formatAngle, formatLevel, formatTime, formatValue, markerSize, deg } from "./format.js";
import { LayerModel, paintOccupancy, type ColourScale } from "./layerModel.js";
import { kRoseRangeDb, roseSvg } from "./rose.js";
import { colour, fromLive, fromRest, kindColour, sectorColourOn, type Shown } from "./shown.js";
import type { RobotPose, Snapshot, ViewerMessage, ViewerSource } from "./gen/sonomap/v1/viewer_pb.js";

// What the browser tests read: how the live view is doing.
interface ViewerStats {
  snapshots: number;
  deltas: number;
  cellsApplied: number;
  paints: number;
  latenciesMs: number[]; // ingest of a delta's newest frame to its pixels on screen
  loadMs: number | null; // navigation start to the first snapshot's pixels
  marks: Record<string, number>; // when each step of the first load was done, ms since navigation start
  errors: string[];
}
const stats: ViewerStats = { snapshots: 0, deltas: 0, cellsApplied: 0, paints: 0, latenciesMs: [], loadMs: null, marks: {}, errors: [] };
const mark = (name: string) => (stats.marks[name] ??= performance.now());
mark("script");
(window as unknown as { __sonomap: ViewerStats }).__sonomap = stats;

const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;
const siteSelect = $<HTMLSelectElement>("site");
const layerSelect = $<HTMLSelectElement>("layer");
const connection = $<HTMLSpanElement>("connection");
const statusLine = $<HTMLSpanElement>("status");


// ---- the map ------------------------------------------------------------

const map = L.map("map", { crs: L.CRS.Simple, minZoom: -2, maxZoom: 8, zoomSnap: 0.25, attributionControl: false });
map.setView([0, 0], 3);
const priorCanvas = document.createElement("canvas");
const layerCanvas = document.createElement("canvas");
let priorOverlay: L.ImageOverlay | null = null;
let layerOverlay: L.ImageOverlay | null = null;
const sourceLayer = L.layerGroup().addTo(map);
const robotLayer = L.layerGroup().addTo(map);
L.control.scale({ imperial: false, metric: true }).addTo(map);

interface Geometry {
  ox: number;
  oy: number;
  resolution: number;
  width: number;
  height: number;
}
let fittedSite = "";

function bounds(g: Geometry): L.LatLngBoundsExpression {
  // CRS.Simple: lat is y, lng is x, both in site metres.
  return [
    [g.oy, g.ox],
    [g.oy + g.height * g.resolution, g.ox + g.width * g.resolution],
  ];
}

// ---- state --------------------------------------------------------------

let site = "";
let engine = "intensity";
let layer = "";
let unit = "";
// The server's colour policy for the shown layer (MapLayer's).
let colourRangeDb = 0;
let roseRangeDb = kRoseRangeDb;
let model: LayerModel | null = null;
let liveSources: ViewerSource[] = [];
// Whose sources the list shows: the engines fused (REST's default, polled
// when the live engine's list changes) or the shown map's engine alone.
let sourceChoice: "fused" | "engine" = "fused";
let fusedLive: RestSource[] = [];
function sourceMethod(): string {
  return sourceChoice === "fused" ? "fused" : engine;
}
// The fused answer lists the sources more likely right than not; "doubtful
// too" asks REST for every fused source (min_confidence=0).
let showDoubtful = false;
function minConfidence(): number | undefined {
  return sourceChoice === "fused" && showDoubtful ? 0 : undefined;
}
let fusedRequest = 0;
let fusedTimer: number | undefined;
function refreshFused(): void {
  if (fusedTimer !== undefined || !site) return;
  // At most once a second: the feed publishes at each store.
  fusedTimer = window.setTimeout(() => {
    fusedTimer = undefined;
    const request = ++fusedRequest;
    api
      .sources(site, "fused", undefined, minConfidence())
      .then((all) => {
        if (request !== fusedRequest) return;
        fusedLive = all;
        if (mode.kind === "live" && sourceChoice === "fused") drawSources();
      })
      .catch((e) => showStatus(String(e)));
  }, 1000);
}
type Mode = { kind: "live" } | { kind: "session"; id: number; sources: RestSource[] } | { kind: "changes"; from: number; to: number; changes: Change[] };
let mode: Mode = { kind: "live" };
let selected: { x: number; y: number } | null = null;
const robots = new Map<string, { marker: L.Marker; path: L.Polyline; pose: RobotPose }>();
let sessions: Session[] = [];
let authOn = false;

function readHash(): void {
  const h = new URLSearchParams(location.hash.slice(1));
  site = h.get("site") ?? site;
  const m = h.get("map");
  if (m && m.includes("/")) [engine, layer] = m.split("/", 2);
}
function writeHash(): void {
  const h = new URLSearchParams({ site, map: `${engine}/${layer}` });
  history.replaceState(null, "", `#${h.toString()}`);
}

function showStatus(text: string): void {
  statusLine.textContent = text;
}
function setConnection(state: ChannelState, detail: string): void {
  connection.className = `connection ${state}`;
  connection.textContent = detail;
  if (state === "offline" && authOn) void checkSignedIn();
}

// ---- the live channel ---------------------------------------------------

const wsUrl = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws/viewer`;
const channel = new LiveChannel(wsUrl, onMessage, setConnection);

let subscribed = false;
function subscribe(): void {
  if (!site) return;
  subscribed = true;
  writeHash();
  channel.subscribe({ site, engine, layer });
}

function onMessage(m: ViewerMessage): void {
  try {
    switch (m.kind.case) {
      case "snapshot":
        return onSnapshot(m.kind.value);
      case "layerDelta": {
        const d = m.kind.value;
        if (!model || d.engine !== engine || d.layer !== layer) return; // for a subscription since replaced
        stats.cellsApplied += model.applyDelta(d.indices, d.values);
        stats.deltas++;
        pendingLatencies.push(d.newestReceivedUnixMs);
        schedulePaint();
        return;
      }
      case "sources":
        if (m.kind.value.engine !== engine) return;
        liveSources = m.kind.value.sources;
        refreshFused();
        if (mode.kind === "live") drawSources();
        return;
      case "robots":
        return drawRobots(m.kind.value.robots, false);
      case "session":
        return void refreshSessions();
      case "status":
        return showStatus(m.kind.value.message);
    }
  } catch (e) {
    stats.errors.push(String(e));
    showStatus(`viewer error: ${String(e)}`);
  }
}

function onSnapshot(s: Snapshot): void {
  mark("snapshot");
  stats.snapshots++;
  showStatus("");
  const prior = s.priorMap!;
  const g: Geometry = {
    ox: prior.origin?.x ?? 0,
    oy: prior.origin?.y ?? 0,
    resolution: prior.resolution,
    width: prior.width,
    height: prior.height,
  };
  priorCanvas.width = layerCanvas.width = g.width;
  priorCanvas.height = layerCanvas.height = g.height;
  priorCanvas.getContext("2d")!.putImageData(new ImageData(paintOccupancy(g.width, g.height, prior.cells), g.width, g.height), 0, 0);
  mark("occupancy");
  priorOverlay?.remove();
  layerOverlay?.remove();
  priorOverlay = canvasOverlay(priorCanvas, bounds(g), { zIndex: 1 }).addTo(map);
  layerOverlay = canvasOverlay(layerCanvas, bounds(g), { zIndex: 2 }).addTo(map);
  if (fittedSite !== s.site) {
    map.fitBounds(bounds(g) as L.LatLngBoundsLiteral);
    fittedSite = s.site;
  }
  const l = s.layer!;
  engine = l.engine;
  layer = l.layer;
  unit = l.unit;
  colourRangeDb = l.colourRangeDb;
  roseRangeDb = l.roseRangeDb > 0 ? l.roseRangeDb : kRoseRangeDb;
  model = new LayerModel(l.width, l.height, new Float32Array(l.width * l.height).fill(NaN));
  if (s.layerCells) model.applyDelta(s.layerCells.indices, s.layerCells.values);
  mark("model");
  $("note").textContent = s.note || l.description;
  // The engines and layers there are to choose from.
  layerSelect.replaceChildren(
    ...s.engines.flatMap((e) =>
      e.layers.map((name) => new Option(`${e.engine}: ${name}`, `${e.engine}/${name}`, false, e.engine === engine && name === layer)),
    ),
  );
  writeHash();
  liveSources = s.sources?.sources ?? [];
  refreshFused();
  for (const r of robots.values()) {
    r.marker.remove();
    r.path.remove();
  }
  robots.clear();
  drawRobots(s.robots?.robots ?? [], true);
  pendingLatencies.length = 0;
  mark("robots");
  paint();
  mark("paint");
  mark("painted");
  if (stats.loadMs === null) requestAnimationFrame(() => (stats.loadMs = performance.now()));
  if (mode.kind === "live") drawSources();
  void refreshSessions();
}

// ---- painting -----------------------------------------------------------

const pendingLatencies: number[] = [];
let paintQueued = false;
function schedulePaint(): void {
  if (paintQueued) return;
  paintQueued = true;
  requestAnimationFrame(() => {
    paintQueued = false;
    paint();
    const now = Date.now();
    for (const received of pendingLatencies) if (received > 0) stats.latenciesMs.push(now - received);
    pendingLatencies.length = 0;
    if (stats.latenciesMs.length > 10000) stats.latenciesMs.splice(0, 5000);
  });
}

let currentScale: ColourScale | null = null;
function paint(): void {
  if (!model) return;
  currentScale = model.scale(unit, colourRangeDb);
  const pixels = model.paint(currentScale, colour);
  layerCanvas.getContext("2d")!.putImageData(new ImageData(pixels, model.width, model.height), 0, 0);
  stats.paints++;
  drawLegend(currentScale);
}

function drawLegend(scale: ColourScale | null): void {
  const box = $("legend");
  if (!scale) {
    box.textContent = "nothing mapped yet";
    return;
  }
  let bar = box.querySelector("canvas");
  if (!bar) {
    box.textContent = "";
    bar = document.createElement("canvas");
    bar.width = 256;
    bar.height = 1;
    const ctx = bar.getContext("2d")!;
    for (let i = 0; i < 256; ++i) {
      const [r, g, b] = colour(i / 255);
      ctx.fillStyle = `rgb(${r},${g},${b})`;
      ctx.fillRect(i, 0, 1, 1);
    }
    const ticks = document.createElement("div");
    ticks.className = "ticks";
    box.append(bar, ticks);
  }
  const ticks = box.querySelector(".ticks")!;
  const mid = (scale.min + scale.max) / 2;
  const u = scale.unit === "probability" ? "" : ` ${scale.unit}`;
  ticks.replaceChildren(
    ...[scale.min, mid, scale.max].map((v, i) => {
      const span = document.createElement("span");
      span.textContent = formatValue(v, scale.unit) + (i === 2 ? u : "");
      return span;
    }),
  );
  box.title = scale.unit === "probability" ? "probability" : scale.unit;
}

// ---- sources ------------------------------------------------------------

const sectorColour = (levelDb: number) => sectorColourOn(currentScale, levelDb);


function shownSources(): Shown[] {
  if (mode.kind === "live") return sourceChoice === "fused" ? fusedLive.map((s) => fromRest(s)) : liveSources.map(fromLive);
  if (mode.kind === "session") return mode.sources.map((s) => fromRest(s));
  return mode.changes.filter((c) => c.to || c.from).map((c) => fromRest((c.to ?? c.from)!, c.kind));
}



function sourceIcon(s: Shown, isSelected: boolean, loudestDb: number | undefined): L.DivIcon {
  const size = markerSize(s.levelDb, s.probability, loudestDb);
  let html: string;
  if (s.sectors.length) {
    html = roseSvg(s.sectors, size, { directionRad: s.directionRad, colour: sectorColour, rangeDb: roseRangeDb });
  } else {
    const fill = s.label ? kindColour[s.label] ?? "#e53935" : "#e53935";
    html = `<svg xmlns="http://www.w3.org/2000/svg" width="${size}" height="${size}"><circle cx="${size / 2}" cy="${size / 2}" r="${size / 2 - 1}" fill="${fill}" fill-opacity="0.8" stroke="#000" stroke-width="${s.onWall ? 2 : 1}"/></svg>`;
  }
  if (s.label) html = `<div style="outline: 3px solid ${kindColour[s.label] ?? "#000"}; border-radius: 50%">${html}</div>`;
  return L.divIcon({ html, className: `source-icon${isSelected ? " selected" : ""}`, iconSize: [size, size], iconAnchor: [size / 2, size / 2] });
}

function isSelected(s: Shown): boolean {
  return selected !== null && Math.hypot(selected.x - s.x, selected.y - s.y) < 0.3;
}

function drawSources(): void {
  const list = shownSources();
  const levels = list.map((s) => s.levelDb).filter((l): l is number => l !== undefined && Number.isFinite(l));
  const loudest = levels.length ? Math.max(...levels) : undefined;
  sourceLayer.clearLayers();
  const body = $("sources").querySelector("tbody")!;
  body.replaceChildren();
  list.forEach((s, i) => {
    const marker = L.marker([s.y, s.x], { icon: sourceIcon(s, isSelected(s), loudest), title: `source ${i + 1}`, keyboard: true });
    marker.on("click", () => select(s, i));
    marker.addTo(sourceLayer);
    const row = document.createElement("tr");
    row.dataset.x = s.x.toFixed(3);
    row.dataset.y = s.y.toFixed(3);
    if (isSelected(s)) row.className = "selected";
    const level =
      s.levelDb !== undefined ? formatLevel(s.levelDb) : s.confidence !== undefined ? `c ${s.confidence.toFixed(2)}` : s.probability !== undefined ? `p ${s.probability.toFixed(2)}` : "–";
    const cells = [s.label ? `${i + 1} ${s.label}` : `${i + 1}`, `${s.x.toFixed(2)}, ${s.y.toFixed(2)}`, level, formatAngle(s.directionRad)];
    row.replaceChildren(...cells.map((t) => Object.assign(document.createElement("td"), { textContent: t })));
    row.addEventListener("click", () => select(s, i));
    body.append(row);
  });
  const title = mode.kind === "live" ? `Sources (${sourceMethod()}, live)` : mode.kind === "session" ? `Sources at the end of session ${mode.id}` : `Changes, session ${mode.from} → ${mode.to}`;
  $("sources-title").textContent = title;
  $("sources-mode").textContent = list.length ? "" : mode.kind === "live" ? "none yet" : "none";
  $<HTMLButtonElement>("live").hidden = mode.kind === "live";
  if (selected) {
    const still = list.findIndex(isSelected);
    if (still >= 0) showDetails(list[still], still);
    else $("details").hidden = true;
  }
}

function select(s: Shown, i: number): void {
  selected = { x: s.x, y: s.y };
  drawSources();
  showDetails(s, i);
}

let detailsRequest = 0;
function showDetails(s: Shown, i: number): void {
  $("details").hidden = false;
  $("details-name").textContent = `${i + 1}${s.label ? ` (${s.label})` : ""}`;
  $("details-rose").innerHTML = s.sectors.length ? roseSvg(s.sectors, 160, { directionRad: s.directionRad, colour: sectorColour, rangeDb: roseRangeDb }) : "";
  const facts: [string, string][] = [
    ["position", `x ${s.x.toFixed(2)} m, y ${s.y.toFixed(2)} m`],
    ["level re 1 m", formatLevel(s.levelDb)],
    ["faces", formatAngle(s.directionRad)],
  ];
  if (s.confidence !== undefined) facts.push(["confidence", s.confidence.toFixed(2)]);
  if (s.uncertaintyM !== undefined) facts.push(["uncertainty", `${s.uncertaintyM.toFixed(2)} m`]);
  if (s.placement) facts.push(["placement", s.placement.replace("_", " ")]);
  if (s.engines) facts.push(["found by", s.engines.join(", ")]);
  if (s.probability !== undefined) facts.push(["probability", s.probability.toFixed(2)]);
  if (s.onWall !== undefined && !s.placement) facts.push(["on a wall", s.onWall ? "yes" : "no"]);
  facts.push(["sessions seen", "…"]);
  const dl = $("details-facts");
  dl.replaceChildren(...facts.flatMap(([k, v]) => [Object.assign(document.createElement("dt"), { textContent: k }), Object.assign(document.createElement("dd"), { textContent: v })]));
  const tbody = $("details-sectors").querySelector("tbody")!;
  tbody.replaceChildren(
    ...s.sectors.map((q) => {
      const row = document.createElement("tr");
      const cells = [`${deg(q.fromRad).toFixed(0)}–${deg(q.toRad).toFixed(0)}°`, q.count ? formatLevel(q.levelDb) : "not observed", String(q.count)];
      row.replaceChildren(...cells.map((t) => Object.assign(document.createElement("td"), { textContent: t })));
      return row;
    }),
  );
  const session = mode.kind === "session" ? mode.id : undefined;
  const url = api.sourcesUrl(site, sourceMethod(), session, minConfidence());
  const link = $<HTMLAnchorElement>("details-link");
  link.href = url;
  link.textContent = `REST: ${url}`;
  // The sessions that heard it: REST keeps them with each source.
  const request = ++detailsRequest;
  api
    .sources(site, sourceMethod(), session, minConfidence())
    .then((all) => {
      if (request !== detailsRequest) return;
      const match = all.find((r) => Math.hypot(r.x - s.x, r.y - s.y) < 0.3);
      const seen = match && match.first_session ? (match.first_session === match.last_session ? `${match.first_session}` : `${match.first_session} to ${match.last_session}`) : "no ended session yet";
      dl.lastElementChild!.textContent = seen;
    })
    .catch((e) => (dl.lastElementChild!.textContent = String(e)));
}

// ---- robots -------------------------------------------------------------

function robotIcon(theta: number, live: boolean): L.DivIcon {
  const rot = (-theta * 180) / Math.PI; // world counterclockwise, screen clockwise
  const fill = live ? "#1565c0" : "#90a4ae";
  const html = `<svg xmlns="http://www.w3.org/2000/svg" width="22" height="22" viewBox="-11 -11 22 22"><g transform="rotate(${rot.toFixed(1)})"><path d="M10,0 L-7,-7 L-3,0 L-7,7 Z" fill="${fill}" stroke="#fff" stroke-width="1.2"/></g></svg>`;
  return L.divIcon({ html, className: "robot-icon", iconSize: [22, 22], iconAnchor: [11, 11] });
}

function drawRobots(poses: RobotPose[], withTrajectories: boolean): void {
  for (const p of poses) {
    const pose = p.pose;
    if (!pose) continue;
    let r = robots.get(p.robot);
    if (!r || r.pose.sessionId !== p.sessionId) {
      r?.marker.remove();
      r?.path.remove();
      const path = L.polyline(withTrajectories ? p.trajectory.map((q) => [q.y, q.x] as L.LatLngTuple) : [], { color: "#1565c0", weight: 2, opacity: 0.7 }).addTo(robotLayer);
      const marker = L.marker([pose.y, pose.x], { icon: robotIcon(pose.theta, p.live), title: p.robot, zIndexOffset: 1000 }).addTo(robotLayer);
      r = { marker, path, pose: p };
      robots.set(p.robot, r);
    }
    const last = r.path.getLatLngs() as L.LatLng[];
    const tail = last[last.length - 1];
    if (!tail || Math.hypot(tail.lng - pose.x, tail.lat - pose.y) >= 0.05) r.path.addLatLng([pose.y, pose.x]);
    r.marker.setLatLng([pose.y, pose.x]);
    r.marker.setIcon(robotIcon(pose.theta, p.live));
    r.pose = p;
  }
  $("robots").replaceChildren(
    ...[...robots.values()].map(({ pose: p }) => {
      const li = document.createElement("li");
      const q = p.pose!;
      li.textContent = `${p.robot} (session ${p.sessionId}${p.live ? ", live" : ", ended"}): x ${q.x.toFixed(2)}, y ${q.y.toFixed(2)}, heading ${formatAngle(q.theta)}`;
      return li;
    }),
  );
}

// ---- sessions -----------------------------------------------------------

let sessionsTimer: number | undefined;
function refreshSessions(): Promise<void> {
  window.clearTimeout(sessionsTimer);
  return new Promise((resolve) => {
    sessionsTimer = window.setTimeout(async () => {
      try {
        sessions = await api.sessions(site);
        drawSessions();
      } catch (e) {
        showStatus(String(e));
      }
      resolve();
    }, 200);
  });
}

function drawSessions(): void {
  const body = $("sessions").querySelector("tbody")!;
  body.replaceChildren(
    ...sessions.map((s) => {
      const row = document.createElement("tr");
      const cells = [String(s.id), s.robot, formatTime(s.started_at), s.ended_at ? formatTime(s.ended_at) : s.status];
      row.replaceChildren(...cells.map((t) => Object.assign(document.createElement("td"), { textContent: t })));
      const td = document.createElement("td");
      const button = Object.assign(document.createElement("button"), { textContent: "sources", disabled: !s.ended_at });
      button.title = s.ended_at ? `the sources as the map showed them at the end of session ${s.id}` : "the session has not ended";
      button.addEventListener("click", () => void showSession(s.id));
      td.append(button);
      row.append(td);
      return row;
    }),
  );
  // By default the last two ended sessions; a choice the user made stays.
  const ended = sessions.filter((s) => s.ended_at);
  for (const [id, pick] of [["from-session", ended.length - 2], ["to-session", ended.length - 1]] as const) {
    const select = $<HTMLSelectElement>(id);
    const keep = select.dataset.chosen === "yes" ? select.value : "";
    select.replaceChildren(...ended.map((s) => new Option(`${s.id} (${s.robot})`, String(s.id))));
    if (keep && ended.some((s) => String(s.id) === keep)) select.value = keep;
    else if (pick >= 0) select.value = String(ended[pick].id);
  }
}

async function showSession(id: number): Promise<void> {
  try {
    mode = { kind: "session", id, sources: await api.sources(site, sourceMethod(), id, minConfidence()) };
    drawSources();
  } catch (e) {
    showStatus(String(e));
  }
}

for (const id of ["from-session", "to-session"]) $(id).addEventListener("change", () => ($(id).dataset.chosen = "yes"));
$("compare").addEventListener("click", async () => {
  const from = Number($<HTMLSelectElement>("from-session").value);
  const to = Number($<HTMLSelectElement>("to-session").value);
  if (!from || !to) return showStatus("two ended sessions are needed to compare");
  try {
    mode = { kind: "changes", from, to, changes: (await api.changes(site, sourceMethod(), from, to)).changes };
    drawSources();
  } catch (e) {
    showStatus(String(e));
  }
});
$("live").addEventListener("click", () => {
  mode = { kind: "live" };
  drawSources();
});
// Another list of sources: back to live, nothing selected, the fused
// answer fetched again when it is the one shown.
function sourcesChosen(): void {
  mode = { kind: "live" };
  selected = null;
  $("details").hidden = true;
  $("source-doubtful-label").hidden = sourceChoice !== "fused";
  if (sourceChoice === "fused") refreshFused();
  drawSources();
}
$<HTMLSelectElement>("source-method").addEventListener("change", (e) => {
  sourceChoice = (e.target as HTMLSelectElement).value === "engine" ? "engine" : "fused";
  sourcesChosen();
});
$<HTMLInputElement>("source-doubtful").addEventListener("change", (e) => {
  showDoubtful = (e.target as HTMLInputElement).checked;
  sourcesChosen();
});

// ---- controls, sign-in, start -------------------------------------------

siteSelect.addEventListener("change", () => {
  site = siteSelect.value;
  fusedLive = [];
  ++fusedRequest;
  layer = "";
  mode = { kind: "live" };
  selected = null;
  $("details").hidden = true;
  subscribe();
});
layerSelect.addEventListener("change", () => {
  [engine, layer] = layerSelect.value.split("/", 2);
  if (mode.kind !== "live") mode = { kind: "live" };
  subscribe();
});
$("logout").addEventListener("click", async () => {
  await api.logout();
  location.reload();
});

async function loadSites(): Promise<void> {
  const sites = await api.sites();
  if (!sites.length) {
    showStatus("no sites yet: waiting for a robot to start a session");
    window.setTimeout(() => void loadSites().catch((e) => showStatus(String(e))), 2000);
    return;
  }
  showStatus("");
  siteSelect.replaceChildren(...sites.map((s) => new Option(s.name, s.name)));
  const wanted = site;
  if (!sites.some((s) => s.name === site)) site = sites[0].name;
  siteSelect.value = site;
  if (site !== wanted || !subscribed) subscribe();
}

const dialog = $<HTMLDialogElement>("signin");
function showSignIn(): void {
  channel.stop();
  if (!dialog.open) dialog.showModal();
}
$("signin-form").addEventListener("submit", async (event) => {
  event.preventDefault();
  const token = $<HTMLInputElement>("token").value.trim();
  try {
    await api.login(token);
    $("signin-error").textContent = "";
    $<HTMLInputElement>("token").value = "";
    dialog.close();
    await start();
  } catch (e) {
    $("signin-error").textContent = e instanceof HttpError ? e.message : String(e);
  }
});

async function checkSignedIn(): Promise<void> {
  try {
    if (!(await api.whoami()).signed_in) showSignIn();
  } catch {
    // the server is away: the channel keeps trying
  }
}

// Who we are first (a few ms on a LAN): a signed-out page opens nothing
// that would be refused. Then the live channel, subscribed at once to a
// bookmarked site, beside the site list.
let started = false;
async function start(): Promise<void> {
  if (!started) {
    started = true;
    readHash();
  }
  try {
    const me = await api.whoami();
    authOn = me.auth;
    $<HTMLButtonElement>("logout").hidden = !me.auth;
    if (!me.signed_in) return showSignIn();
  } catch (e) {
    showStatus(`cannot reach the server: ${String(e)}; retrying`);
    window.setTimeout(() => void start(), 2000);
    return;
  }
  channel.start();
  if (site) subscribe();
  try {
    await loadSites();
  } catch (e) {
    showStatus(String(e));
  }
}

window.addEventListener("error", (e) => stats.errors.push(String(e.message)));
void start();
