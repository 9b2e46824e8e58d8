// The sources: markers on the map (a rose where sectors were measured) and
// the list, in the mode shown (live, one session's, the changes between
// two); the selected source's details; and the fused answer, fetched from
// REST (at most once a second) when the live engine's sources change.
import * as L from "leaflet";
import { api, type RestSource } from "./api.js";
import { $, showStatus } from "./dom.js";
import { deg, formatAngle, formatLevel, markerSize } from "./format.js";
import { historyOf, historySvg } from "./history.js";
import { drawKey } from "./keyView.js";
import { map, sectorColour, sourceLayer } from "./mapView.js";
import { roseSvg } from "./rose.js";
import { fromLive, fromRest, kindColour, matchesFilter, sourcesCsv, type Shown } from "./shown.js";
import { minConfidence, sourceMethod, view } from "./state.js";

function shownSources(): Shown[] {
  const mode = view.mode;
  if (mode.kind === "live") return view.sourceChoice === "fused" ? view.fusedLive.map((s) => fromRest(s)) : view.liveSources.map(fromLive);
  if (mode.kind === "session" || mode.kind === "timeline") return mode.sources.map((s) => fromRest(s));
  return mode.changes.filter((c) => c.to || c.from).map((c) => fromRest((c.to ?? c.from)!, c.kind));
}

let fusedRequest = 0;
let fusedTimer: number | undefined;
export function refreshFused(): void {
  if (fusedTimer !== undefined || !view.site) return;
  // At most once a second: the feed publishes at each store.
  fusedTimer = window.setTimeout(() => {
    fusedTimer = undefined;
    const request = ++fusedRequest;
    api
      .sources(view.site, "fused", undefined, minConfidence())
      .then((all) => {
        if (request !== fusedRequest) return;
        view.fusedLive = all;
        if (view.mode.kind === "live" && view.sourceChoice === "fused") drawSources();
      })
      .catch((e) => showStatus(String(e)));
  }, 1000);
}
// Another site: a fused answer still on its way is not this site's.
export function forgetFused(): void {
  view.fusedLive = [];
  ++fusedRequest;
}

function sourceIcon(s: Shown, isSelected: boolean, loudestDb: number | undefined): L.DivIcon {
  const size = markerSize(s.levelDb, s.probability, loudestDb);
  let html: string;
  if (s.sectors.length) {
    html = roseSvg(s.sectors, size, { directionRad: s.directionRad, colour: sectorColour, rangeDb: view.roseRangeDb });
  } else {
    const fill = s.label ? kindColour[s.label] ?? "#e53935" : "#e53935";
    html = `<svg xmlns="http://www.w3.org/2000/svg" width="${size}" height="${size}"><circle cx="${size / 2}" cy="${size / 2}" r="${size / 2 - 1}" fill="${fill}" fill-opacity="0.8" stroke="#000" stroke-width="${s.onWall ? 2 : 1}"/></svg>`;
  }
  if (s.label) html = `<div style="outline: 3px solid ${kindColour[s.label] ?? "#000"}; border-radius: 50%">${html}</div>`;
  return L.divIcon({ html, className: `source-icon${isSelected ? " selected" : ""}`, iconSize: [size, size], iconAnchor: [size / 2, size / 2] });
}

function isSelected(s: Shown): boolean {
  return view.selected !== null && Math.hypot(view.selected.x - s.x, view.selected.y - s.y) < 0.3;
}

// The CSV export's link, for the list as shown (its object URL is replaced
// with each list).
let csvUrl = "";
function updateExports(list: Shown[]): void {
  const method = sourceMethod();
  $<HTMLAnchorElement>("export-png").href = api.layerPngUrl(view.site, view.engine, view.layer);
  $<HTMLAnchorElement>("export-png").download = `${view.site}-${view.engine}${view.layer ? `-${view.layer}` : ""}.png`;
  $<HTMLAnchorElement>("export-geojson").href = api.geojsonUrl(view.site, method);
  $<HTMLAnchorElement>("export-geojson").download = `${view.site}-${method}.geojson`;
  $<HTMLAnchorElement>("export-ros").href = api.rosExportUrl(view.site);
  $<HTMLAnchorElement>("export-ros").download = `${view.site}-ros-map.zip`;
  if (csvUrl) URL.revokeObjectURL(csvUrl);
  csvUrl = URL.createObjectURL(new Blob([sourcesCsv(list)], { type: "text/csv" }));
  const csv = $<HTMLAnchorElement>("export-csv");
  csv.href = csvUrl;
  const mode = view.mode;
  const what =
    mode.kind === "session" ? `-session-${mode.id}` : mode.kind === "timeline" ? `-session-${mode.session}-at-${mode.tS.toFixed(0)}s` : mode.kind === "changes" ? `-changes-${mode.from}-${mode.to}` : "";
  csv.download = `${view.site}-${mode.kind === "timeline" ? "fused" : method}${what}.csv`;
}

export function drawSources(): void {
  const all = shownSources();
  const mode = view.mode;
  // The filter hides rows and markers, but a source keeps its number.
  const list = all.filter((s, i) => matchesFilter(s, i + 1, view.filter));
  const rank = new Map(all.map((s, i) => [s, i + 1] as const));
  const levels = list.map((s) => s.levelDb).filter((l): l is number => l !== undefined && Number.isFinite(l));
  const loudest = levels.length ? Math.max(...levels) : undefined;
  sourceLayer.clearLayers();
  const body = $("sources").querySelector("tbody")!;
  body.replaceChildren();
  list.forEach((s) => {
    const i = rank.get(s)! - 1;
    const marker = L.marker([s.y, s.x], { icon: sourceIcon(s, isSelected(s), loudest), title: `source ${i + 1}`, keyboard: true });
    marker.on("click", () => select(s, i, false));
    marker.addTo(sourceLayer);
    const row = document.createElement("tr");
    row.dataset.x = s.x.toFixed(3);
    row.dataset.y = s.y.toFixed(3);
    if (isSelected(s)) row.className = "selected";
    const level =
      s.levelDb !== undefined ? formatLevel(s.levelDb) : s.confidence !== undefined ? `c ${s.confidence.toFixed(2)}` : s.probability !== undefined ? `p ${s.probability.toFixed(2)}` : "–";
    const cells = [s.label ? `${i + 1} ${s.label}` : `${i + 1}`, `${s.x.toFixed(2)}, ${s.y.toFixed(2)}`, level, formatAngle(s.directionRad)];
    row.replaceChildren(...cells.map((t) => Object.assign(document.createElement("td"), { textContent: t })));
    row.addEventListener("click", () => select(s, i, true));
    body.append(row);
  });
  // The band every level shown was measured in, said once.
  const units = [...new Set(list.filter((s) => s.levelDb !== undefined).map((s) => s.levelUnit ?? (view.engine === "intensity" ? view.unit : "dB SPL re 1 m")))];
  $("level-unit").textContent = units.length ? `levels: ${units.join("; ")}` : "";
  updateExports(all);
  drawKey(list);
  const title =
    mode.kind === "live"
      ? `Sources (${sourceMethod()}, live)`
      : mode.kind === "session"
        ? `Sources at the end of session ${mode.id}`
        : mode.kind === "timeline"
          ? `Sources (fused) as the map stood at t = ${mode.tS.toFixed(0)} s of session ${mode.session}`
          : `Changes, session ${mode.from} → ${mode.to}`;
  $("sources-title").textContent = title;
  $("sources-mode").textContent = list.length
    ? all.length > list.length ? `${list.length} of ${all.length} shown (filter)` : ""
    : all.length ? `none of the ${all.length} matches the filter` : mode.kind === "live" ? "none yet" : "none";
  $<HTMLButtonElement>("live").hidden = mode.kind === "live";
  // The server keeps the fused answer along a session, not each engine's.
  const answer = $<HTMLSelectElement>("source-method");
  answer.disabled = mode.kind === "timeline";
  answer.title = answer.disabled ? "along a session the server keeps the fused answer" : "";
  if (view.selected) {
    const still = list.find(isSelected);
    if (still) showDetails(still, rank.get(still)! - 1);
    else $("details").hidden = true;
  }
}

// A source chosen in the list is centred and zoomed to (at least 64 px a
// metre, a 5 cm cell 3 px); one clicked on the map stays where it is.
function select(s: Shown, i: number, centre: boolean): void {
  view.selected = { x: s.x, y: s.y };
  drawSources();
  showDetails(s, i);
  if (centre) map.setView([s.y, s.x], Math.min(map.getMaxZoom(), Math.max(map.getZoom(), 6)));
}
export function unselect(): void {
  view.selected = null;
  $("details").hidden = true;
}

let detailsRequest = 0;
function showDetails(s: Shown, i: number): void {
  $("details").hidden = false;
  $("details-name").textContent = `${i + 1}${s.label ? ` (${s.label})` : ""}`;
  $("details-rose").innerHTML = s.sectors.length ? roseSvg(s.sectors, 160, { directionRad: s.directionRad, colour: sectorColour, rangeDb: view.roseRangeDb }) : "";
  const facts: [string, string][] = [
    ["position", `x ${s.x.toFixed(2)} m, y ${s.y.toFixed(2)} m`],
    ["level", s.levelDb === undefined || !Number.isFinite(s.levelDb) ? "–" : `${s.levelDb.toFixed(1)} ${s.levelUnit ?? view.unit}`],
    ["faces", s.directionRad === undefined ? "–" : `${formatAngle(s.directionRad)} (its main radiation direction)`],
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
      const cells = [`${deg(q.fromRad).toFixed(0)}–${(deg(q.fromRad) + ((q.toRad - q.fromRad) * 180) / Math.PI).toFixed(0)}°`, q.count ? formatLevel(q.levelDb) : "not observed", String(q.count)];
      row.replaceChildren(...cells.map((t) => Object.assign(document.createElement("td"), { textContent: t })));
      return row;
    }),
  );
  const session = view.mode.kind === "session" ? view.mode.id : undefined;
  const method = view.mode.kind === "timeline" ? "fused" : sourceMethod();
  const url = api.sourcesUrl(view.site, method, session, minConfidence());
  const link = $<HTMLAnchorElement>("details-link");
  link.href = url;
  link.textContent = `REST: ${url}`;
  // The sessions that heard it: REST keeps them with each source.
  const request = ++detailsRequest;
  api
    .sources(view.site, method, session, minConfidence())
    .then((all) => {
      if (request !== detailsRequest) return;
      const match = all.find((r) => Math.hypot(r.x - s.x, r.y - s.y) < 0.3);
      const seen = match && match.first_session ? (match.first_session === match.last_session ? `${match.first_session}` : `${match.first_session} to ${match.last_session}`) : "no ended session yet";
      dl.lastElementChild!.textContent = seen;
    })
    .catch((e) => (dl.lastElementChild!.textContent = String(e)));
  void drawHistory(s, request, method);
}

// Each ended session's sources, fetched once per site, method and session
// (an ended session's list does not change).
const sessionLists = new Map<string, Promise<RestSource[]>>();
function sessionSources(method: string, session: number): Promise<RestSource[]> {
  const key = `${view.site}|${method}|${session}|${minConfidence() ?? ""}`;
  let list = sessionLists.get(key);
  if (!list) {
    list = api.sources(view.site, method, session, minConfidence());
    list.catch(() => sessionLists.delete(key));
    sessionLists.set(key, list);
  }
  return list;
}

async function drawHistory(s: Shown, request: number, method: string): Promise<void> {
  const box = $("details-history");
  const ended = view.sessions.filter((x) => x.ended_at);
  box.textContent = ended.length ? "…" : "no ended session yet";
  if (!ended.length) return;
  try {
    const lists = await Promise.all(ended.map(async (x) => ({ session: x.id, sources: await sessionSources(method, x.id) })));
    if (request !== detailsRequest) return;
    const points = historyOf(s.x, s.y, lists);
    const unit = s.levelDb !== undefined ? "dB SPL" : s.confidence !== undefined ? "confidence" : "probability";
    box.innerHTML = historySvg(points, unit);
  } catch (e) {
    box.textContent = String(e);
  }
}

// Another list of sources: back to live, nothing selected, the fused
// answer fetched again when it is the one shown.
function sourcesChosen(): void {
  view.mode = { kind: "live" };
  unselect();
  $("source-doubtful-label").hidden = view.sourceChoice !== "fused";
  if (view.sourceChoice === "fused") refreshFused();
  drawSources();
}
$<HTMLSelectElement>("source-method").addEventListener("change", (e) => {
  view.sourceChoice = (e.target as HTMLSelectElement).value === "engine" ? "engine" : "fused";
  sourcesChosen();
});
$<HTMLInputElement>("source-filter").addEventListener("input", (e) => {
  view.filter = (e.target as HTMLInputElement).value;
  drawSources();
});
$<HTMLInputElement>("source-doubtful").addEventListener("change", (e) => {
  view.showDoubtful = (e.target as HTMLInputElement).checked;
  sourcesChosen();
});
