// The Sonomap viewer: the occupancy grid, one layer of a site's map as a
// colour map, the sources with their directivity roses, the robots live,
// the sessions and what changed between two of them. This file wires the
// parts: the live channel's messages to the views, the site and layer
// choosers, sign-in and the start.
//
// Live state comes over /ws/viewer (channel.ts): a snapshot, then deltas.
// Sessions, one session's sources and changes come from REST (api.ts).
// What is shown: state.ts; the map: mapView.ts; the sources, robots and
// sessions: sourcesView.ts, robotsView.ts, sessionsView.ts; what the
// browser tests read: testHooks.ts.
import "leaflet/dist/leaflet.css";
import "./style.css";
import { api } from "./api.js";
import { LiveChannel, type ChannelState } from "./channel.js";
import { $, showStatus } from "./dom.js";
import { LayerModel } from "./layerModel.js";
import { forgetPendingLatencies, paint, schedulePaint, showGrid } from "./mapView.js";
import { clearRobots, drawRobots } from "./robotsView.js";
import { kRoseRangeDb } from "./rose.js";
import { drawSessions, refreshSessions } from "./sessionsView.js";
import { setUpSignIn } from "./signIn.js";
import { drawSources, forgetFused, refreshFused, unselect } from "./sourcesView.js";
import { readHash, view, writeHash } from "./state.js";
import { siteChoices } from "./siteList.js";
import { mark, stats } from "./testHooks.js";
import { closeTimeline } from "./timelineView.js";
import type { Snapshot, ViewerMessage } from "./gen/sonomap/v1/viewer_pb.js";

mark("script");
const siteSelect = $<HTMLSelectElement>("site");
const layerSelect = $<HTMLSelectElement>("layer");
const connection = $<HTMLSpanElement>("connection");

// A notice that stays until the user chooses another site or map: what was
// wrong with a bookmark, and what is shown instead.
function showNotice(text: string): void {
  const notice = $<HTMLSpanElement>("notice");
  notice.textContent = text;
  notice.hidden = !text;
}

function setConnection(state: ChannelState, detail: string): void {
  connection.className = `connection ${state}`;
  connection.textContent = detail;
  if (state === "offline" && view.authOn) void signIn.check();
}

// ---- the live channel ---------------------------------------------------

const wsUrl = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws/viewer`;
const channel = new LiveChannel(wsUrl, onMessage, setConnection);
const signIn = setUpSignIn(() => channel.stop(), () => start());

let subscribed = false;
let fellBack = false; // the default map asked for once after a refusal
function subscribe(): void {
  if (!view.site) return;
  subscribed = true;
  fellBack = false;
  writeHash();
  channel.subscribe({ site: view.site, engine: view.engine, layer: view.layer });
}

function onMessage(m: ViewerMessage): void {
  try {
    switch (m.kind.case) {
      case "snapshot":
        return onSnapshot(m.kind.value);
      case "layerDelta": {
        const d = m.kind.value;
        if (!view.model || d.engine !== view.engine || d.layer !== view.layer) return; // for a subscription since replaced
        stats.cellsApplied += view.model.applyDelta(d.indices, d.values);
        stats.deltas++;
        schedulePaint(d.newestReceivedUnixMs);
        return;
      }
      case "sources":
        if (m.kind.value.engine !== view.engine) return;
        view.liveSources = m.kind.value.sources;
        // Why there was no source is stale once there are some.
        if (view.liveSources.length) $("note").textContent = view.description;
        refreshFused();
        if (view.mode.kind === "live") drawSources();
        return;
      case "robots":
        return drawRobots(m.kind.value.robots, false);
      case "session":
        return void refreshSessions();
      case "status": {
        const status = m.kind.value;
        // A map the site does not have (a bookmark's #map=...): say so and
        // show the site's default map, once, rather than a dead page.
        if (status.subscriptionRefused && (view.engine !== "" || view.layer !== "") && !fellBack) {
          fellBack = true;
          showNotice(`map "${view.engine}/${view.layer}": ${status.message}; showing the site's default map`);
          view.engine = "";
          view.layer = "";
          channel.subscribe({ site: view.site, engine: "", layer: "" });
          return;
        }
        return showStatus(status.message);
      }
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
  showGrid(s.site, s.priorMap!);
  const l = s.layer!;
  view.engine = l.engine;
  view.layer = l.layer;
  view.unit = l.unit;
  view.colourRangeDb = l.colourRangeDb;
  view.roseRangeDb = l.roseRangeDb > 0 ? l.roseRangeDb : kRoseRangeDb;
  view.model = new LayerModel(l.width, l.height, new Float32Array(l.width * l.height).fill(NaN));
  if (s.layerCells) view.model.applyDelta(s.layerCells.indices, s.layerCells.values);
  mark("model");
  view.description = l.description;
  $("note").textContent = s.note || l.description;
  // The engines and layers there are to choose from.
  layerSelect.replaceChildren(
    ...s.engines.flatMap((e) =>
      e.layers.map((name) => new Option(`${e.engine}: ${name}`, `${e.engine}/${name}`, false, e.engine === view.engine && name === view.layer)),
    ),
  );
  writeHash();
  view.liveSources = s.sources?.sources ?? [];
  refreshFused();
  clearRobots();
  drawRobots(s.robots?.robots ?? [], true);
  forgetPendingLatencies();
  mark("robots");
  paint();
  mark("paint");
  mark("painted");
  if (stats.loadMs === null) requestAnimationFrame(() => (stats.loadMs = performance.now()));
  if (view.mode.kind === "live") drawSources();
  void refreshSessions();
}

// ---- the choosers, the start --------------------------------------------

siteSelect.addEventListener("change", () => {
  showNotice("");
  view.site = siteSelect.value;
  forgetFused();
  view.layer = "";
  closeTimeline(); // another site's session
  view.mode = { kind: "live" };
  unselect();
  subscribe();
});
layerSelect.addEventListener("change", () => {
  showNotice("");
  [view.engine, view.layer] = layerSelect.value.split("/", 2);
  if (view.mode.kind !== "live") view.mode = { kind: "live" };
  subscribe();
});

async function loadSites(): Promise<void> {
  const sites = await api.sites();
  if (!sites.length) {
    showStatus("no sites yet: waiting for a robot to start a session");
    window.setTimeout(() => void loadSites().catch((e) => showStatus(String(e))), 2000);
    return;
  }
  showStatus("");
  const choices = siteChoices(sites);
  siteSelect.replaceChildren(...choices.map((s) => new Option(s.label, s.name)));
  const wanted = view.site;
  if (!choices.some((s) => s.name === view.site)) {
    // A bookmarked site that is not there: said, with what there is.
    if (wanted) showNotice(`site "${wanted}" does not exist (the sites: ${choices.map((s) => s.name).join(", ")}); showing "${choices[0].name}"`);
    view.site = choices[0].name;
  }
  siteSelect.value = view.site;
  if (view.site !== wanted || !subscribed) subscribe();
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
    view.authOn = me.auth;
    $<HTMLButtonElement>("logout").hidden = !me.auth;
    if (!me.signed_in) return signIn.ask();
  } catch (e) {
    showStatus(`cannot reach the server: ${String(e)}; retrying`);
    window.setTimeout(() => void start(), 2000);
    return;
  }
  channel.start();
  if (view.site) subscribe();
  try {
    await loadSites();
  } catch (e) {
    showStatus(String(e));
  }
}

const timeZone = $<HTMLSelectElement>("time-zone");
timeZone.value = view.timeZone;
timeZone.addEventListener("change", () => {
  view.timeZone = timeZone.value === "utc" ? "utc" : "local";
  localStorage.setItem("sonomap.timeZone", view.timeZone);
  drawSessions();
});

window.addEventListener("error", (e) => stats.errors.push(String(e.message)));
void start();
