// A session's timeline: scrub through it to see where the robot was, its
// path so far, and what it heard there (the DoA peaks of the frame as rays
// from the robot, the strongest darkest; the last second's fainter), with
// the site's fused sources as the map stood then (the list and the markers:
// the server keeps them every 30 s of the session and at its end). From
// REST's /sessions/{id}/timeline, fetched once; every step is drawn from it
// in the page.
import * as L from "leaflet";
import { api, type Timeline } from "./api.js";
import { $, showStatus } from "./dom.js";
import { map } from "./mapView.js";
import { drawSources } from "./sourcesView.js";
import { view } from "./state.js";
import { stats } from "./testHooks.js";

const layer = L.layerGroup();
const path = L.polyline([], { color: "#6a1b9a", weight: 2, opacity: 0.9, interactive: false });
const robot = L.circleMarker([0, 0], { radius: 6, color: "#fff", weight: 2, fillColor: "#6a1b9a", fillOpacity: 1, interactive: false });
const rays = L.layerGroup();
layer.addLayer(path).addLayer(rays).addLayer(robot);
let shown: Timeline | null = null;
let shownHistory = -1; // the entry of sources_history the list shows
const slider = $<HTMLInputElement>("timeline-slider");
const kRayM = 4; // how far a ray is drawn, metres
const kRecentS = 1; // the peaks of the last second, fainter

export async function openTimeline(site: string, session: number): Promise<void> {
  try {
    const t = await api.timeline(site, session);
    if (!t.frames.length) return showStatus(`session ${session} has no frames yet`);
    shown = t;
    shownHistory = -1;
    slider.max = String(t.frames.length - 1);
    slider.value = "0";
    $("timeline-title").textContent = `Session ${t.session} (${t.robot}), ${t.method ?? "no"} peaks`;
    $("timeline").hidden = false;
    layer.addTo(map);
    draw(0);
  } catch (e) {
    showStatus(String(e));
  }
}

export function closeTimeline(): void {
  shown = null;
  layer.remove();
  $("timeline").hidden = true;
  if (view.mode.kind === "timeline") {
    view.mode = { kind: "live" };
    drawSources();
  }
}

// The newest state of the map at frame `seq`: the last entry from it or
// before (-1 when the server kept none, as for a session mapped before it did).
function historyAt(t: Timeline, seq: number): number {
  let k = -1;
  while (k + 1 < t.sources_history.length && t.sources_history[k + 1].from_seq <= seq) ++k;
  return k;
}

function draw(index: number): void {
  const t = shown;
  if (!t) return;
  const f = t.frames[index];
  path.setLatLngs(t.frames.slice(0, index + 1).map((p) => [p.y, p.x] as L.LatLngTuple));
  robot.setLatLng([f.y, f.x]);
  rays.clearLayers();
  // The last second's frames, oldest first, so that the frame shown is on top.
  let first = index;
  while (first > 0 && f.t_s - t.frames[first - 1].t_s <= kRecentS) --first;
  for (let i = first; i <= index; ++i) {
    const g = t.frames[i];
    const now = i === index;
    g.peaks.forEach((p, k) => {
      const a = (p.azimuth_deg * Math.PI) / 180;
      const line = L.polyline(
        [
          [g.y, g.x],
          [g.y + kRayM * Math.sin(a), g.x + kRayM * Math.cos(a)],
        ],
        { color: k === 0 ? "#d81b60" : "#f06292", weight: now ? 2 : 1, opacity: now ? 0.9 : 0.25, interactive: false },
      );
      rays.addLayer(line);
    });
  }
  const k = historyAt(t, f.seq);
  if (k !== shownHistory || view.mode.kind !== "timeline") {
    shownHistory = k;
    const h = t.sources_history[k];
    view.mode = { kind: "timeline", session: t.session, tS: h ? h.t_s : 0, sources: h ? h.sources : [] };
    drawSources();
  }
  const peaks = f.peaks.map((p) => `${p.azimuth_deg.toFixed(0)}° (${p.over_median_db.toFixed(1)} dB over the scan's median)`).join(", ");
  $("timeline-time").textContent =
    `t = ${f.t_s.toFixed(1)} s of ${t.duration_s.toFixed(1)} s, frame ${f.seq}` +
    (t.every_nth_frame > 1 ? ` (1 frame in ${t.every_nth_frame} shown)` : "") +
    ` · robot at ${f.x.toFixed(2)}, ${f.y.toFixed(2)} m heading ${f.heading_deg.toFixed(0)}° · peaks: ${peaks || "none"}` +
    (k < 0 ? " · no state of the map was kept for this part of the session" : "");
}

slider.addEventListener("input", () => {
  const started = performance.now();
  draw(Number(slider.value));
  requestAnimationFrame(() => {
    stats.scrubMs.push(performance.now() - started);
    if (stats.scrubMs.length > 1000) stats.scrubMs.splice(0, 500);
  });
});
$("timeline-close").addEventListener("click", closeTimeline);
