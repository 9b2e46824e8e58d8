// The map: the site's occupancy grid and the shown layer as canvases on a
// Leaflet map in site metres (CRS.Simple: y up), its legend, and the layers
// the sources and robots are drawn on. Painting is batched to one per
// animation frame; each paint records the deltas' ingest-to-pixels latency.
import * as L from "leaflet";
import { canvasOverlay } from "./canvasOverlay.js";
import { $ } from "./dom.js";
import { formatValue } from "./format.js";
import { paintOccupancy, type ColourScale } from "./layerModel.js";
import { colour, sectorColourOn } from "./shown.js";
import { view } from "./state.js";
import { stats } from "./testHooks.js";
import type { OccupancyGridMap } from "./gen/sonomap/v1/map_pb.js";

export const map = L.map("map", { crs: L.CRS.Simple, minZoom: -2, maxZoom: 8, zoomSnap: 0.25, attributionControl: false });
map.setView([0, 0], 3);
const priorCanvas = document.createElement("canvas");
const layerCanvas = document.createElement("canvas");
let priorOverlay: L.ImageOverlay | null = null;
let layerOverlay: L.ImageOverlay | null = null;
export const sourceLayer = L.layerGroup().addTo(map);
export const robotLayer = L.layerGroup().addTo(map);
L.control.scale({ imperial: false, metric: true }).addTo(map);

// Under the cursor: x, y in site metres and the shown layer's value there
// (a sparse layer's nearest value within its disc, as painted).
const Readout = L.Control.extend({
  onAdd() {
    const div = L.DomUtil.create("div", "readout");
    div.id = "readout";
    div.textContent = "x –, y – m";
    return div;
  },
});
new Readout({ position: "bottomright" }).addTo(map);
let origin = { x: 0, y: 0 };
map.on("mousemove", (e: L.LeafletMouseEvent) => {
  const x = e.latlng.lng;
  const y = e.latlng.lat;
  const value = valueAt(x, y);
  const unit = view.unit === "probability" ? "" : ` ${view.unit.split(",")[0]}`;
  $("readout").textContent = `x ${x.toFixed(2)} m, y ${y.toFixed(2)} m` + (value === null ? "" : ` · ${formatValue(value, view.unit)}${unit}`);
});
map.on("mouseout", () => ($("readout").textContent = "x –, y – m"));
export function valueAt(x: number, y: number): number | null {
  const model = view.model;
  if (!model || !view.resolution) return null;
  const cx = Math.floor((x - origin.x) / view.resolution);
  const cy = Math.floor((y - origin.y) / view.resolution);
  const reach = Math.ceil(currentStamp); // as last painted: no pass over the cells per mouse move
  let best: number | null = null;
  let bestD = Infinity;
  for (let dy = -reach; dy <= reach; ++dy)
    for (let dx = -reach; dx <= reach; ++dx) {
      const gx = cx + dx;
      const gy = cy + dy;
      if (gx < 0 || gy < 0 || gx >= model.width || gy >= model.height) continue;
      const v = model.values[gy * model.width + gx];
      const d = dx * dx + dy * dy;
      if (Number.isFinite(v) && d < bestD) (best = v), (bestD = d);
    }
  return best;
}

let fittedSite = "";

// The site's grid: canvases of its size on its bounds, the prior map
// painted; the view fitted to it the first time the site is shown.
export function showGrid(site: string, prior: OccupancyGridMap): void {
  const g = { ox: prior.origin?.x ?? 0, oy: prior.origin?.y ?? 0, resolution: prior.resolution, width: prior.width, height: prior.height };
  view.resolution = g.resolution;
  origin = { x: g.ox, y: g.oy };
  priorCanvas.width = layerCanvas.width = g.width;
  priorCanvas.height = layerCanvas.height = g.height;
  priorCanvas.getContext("2d")!.putImageData(new ImageData(paintOccupancy(g.width, g.height, prior.cells), g.width, g.height), 0, 0);
  // CRS.Simple: lat is y, lng is x, both in site metres.
  const bounds: L.LatLngBoundsLiteral = [
    [g.oy, g.ox],
    [g.oy + g.height * g.resolution, g.ox + g.width * g.resolution],
  ];
  priorOverlay?.remove();
  layerOverlay?.remove();
  priorOverlay = canvasOverlay(priorCanvas, bounds, { zIndex: 1 }).addTo(map);
  layerOverlay = canvasOverlay(layerCanvas, bounds, { zIndex: 2 }).addTo(map);
  if (fittedSite !== site) {
    map.fitBounds(bounds, { animate: false }); // the first view: nothing to animate from (and no zoom in flight that would swallow the next setView)
    fittedSite = site;
  }
}

// The scale and disc radius (cells) of the last paint; a rose sector's colour on it.
let currentScale: ColourScale | null = null;
let currentStamp = 0;
export const sectorColour = (levelDb: number) => sectorColourOn(currentScale, levelDb);

// A sparse layer's cells are painted as discs at least kStampPx across on
// the screen at the current zoom (CRS.Simple: 2^zoom pixels per metre).
const kStampPx = 7;
function stampCells(): number {
  const model = view.model;
  if (!model || !view.resolution || !model.sparse()) return 0;
  const cellPx = Math.pow(2, map.getZoom()) * view.resolution;
  return cellPx >= kStampPx ? 0 : kStampPx / 2 / cellPx;
}
map.on("zoomend", () => paint());
stats.mapView = () => ({ x: map.getCenter().lng, y: map.getCenter().lat, zoom: map.getZoom() });
stats.setView = (x, y, zoom) => {
  map.setView([y, x], zoom, { animate: false });
  paint();
};

export function paint(): void {
  const model = view.model;
  if (!model) return;
  currentScale = model.scale(view.unit, view.colourRangeDb);
  currentStamp = stampCells();
  const pixels = model.paint(currentScale, colour, undefined, currentStamp);
  layerCanvas.getContext("2d")!.putImageData(new ImageData(pixels, model.width, model.height), 0, 0);
  stats.paints++;
  drawLegend(currentScale);
}

// A delta applied: painted at the next animation frame, with the others
// that came before it; `receivedUnixMs` is its newest frame's ingest time.
const pendingLatencies: number[] = [];
let paintQueued = false;
export function schedulePaint(receivedUnixMs: number): void {
  pendingLatencies.push(receivedUnixMs);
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
// A new snapshot: the deltas before it are not its latency.
export function forgetPendingLatencies(): void {
  pendingLatencies.length = 0;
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
