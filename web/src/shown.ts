// What the viewer shows of a source, from either of its two origins (the
// live channel's ViewerSource, REST's source), and the colours it is drawn
// in. Pure: no DOM, no map (tests/shown.test.ts).
import { interpolateViridis } from "d3-scale-chromatic";
import type { RestSource } from "./api.js";
import type { ColourScale } from "./layerModel.js";
import type { RoseSector } from "./rose.js";
import type { ViewerSource } from "./gen/sonomap/v1/viewer_pb.js";

export interface Shown {
  x: number;
  y: number;
  levelDb?: number;
  directionRad?: number;
  probability?: number;
  onWall?: boolean;
  sectors: RoseSector[];
  label: string; // a change's kind, in the changes view
  // The fused answer's.
  confidence?: number;
  uncertaintyM?: number;
  placement?: string;
  engines?: string[];
  levelUnit?: string; // REST's level_unit: "dB SPL re 1 m, 1-5 kHz"
}

// A CSS colour ("#rrggbb" or "rgb(r, g, b)") as its three bytes; black otherwise.
export function rgbOf(css: string): [number, number, number] {
  const hex = /^#([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})$/i.exec(css);
  if (hex) return [parseInt(hex[1], 16), parseInt(hex[2], 16), parseInt(hex[3], 16)];
  const m = /rgb\((\d+),\s*(\d+),\s*(\d+)\)/.exec(css);
  return m ? [Number(m[1]), Number(m[2]), Number(m[3])] : [0, 0, 0];
}
// The layers' colour map: viridis, t in [0, 1].
export const colour = (t: number) => rgbOf(interpolateViridis(t));

export function fromLive(s: ViewerSource): Shown {
  return {
    x: s.x,
    y: s.y,
    levelDb: s.levelDb,
    directionRad: s.directionRad,
    probability: s.probability,
    onWall: s.onWall,
    sectors: s.sectors.map((q) => ({ fromRad: q.fromRad, toRad: q.toRad, levelDb: q.levelDb, count: q.count })),
    label: "",
  };
}

// REST's source: degrees become radians, a missing level stays missing; a
// change's kind is its label. Only the fused answer (it lists its engines)
// carries a confidence.
export function fromRest(s: RestSource, label = ""): Shown {
  const rad = (d: number) => (d * Math.PI) / 180;
  return {
    x: s.x,
    y: s.y,
    levelDb: s.level_db ?? undefined,
    directionRad: s.direction_deg == null ? undefined : rad(s.direction_deg),
    probability: s.probability,
    onWall: s.on_wall,
    sectors: (s.sectors ?? []).map((q) => ({ fromRad: rad(q.from_deg), toRad: rad(q.to_deg), levelDb: q.level_db ?? NaN, count: q.count })),
    label,
    confidence: s.engines ? s.confidence : undefined,
    uncertaintyM: s.uncertainty_m,
    placement: s.placement,
    engines: s.engines,
    levelUnit: s.level_unit,
  };
}

// Whether a source (rank from 1) matches the list's filter: every word of
// `query` is found in what its row says (its number, change kind,
// placement, engines, position, level).
export function matchesFilter(s: Shown, rank: number, query: string): boolean {
  const words = query.toLowerCase().split(/\s+/).filter(Boolean);
  if (!words.length) return true;
  const text = [
    `#${rank}`,
    String(rank),
    s.label,
    s.placement?.replace("_", " ") ?? "",
    s.placement ?? "",
    ...(s.engines ?? []),
    s.x.toFixed(2),
    s.y.toFixed(2),
    s.levelDb !== undefined ? `${s.levelDb.toFixed(1)} dB` : "",
    s.onWall ? "on wall" : "",
  ]
    .join(" ")
    .toLowerCase();
  return words.every((w) => text.includes(w));
}

// The shown sources as CSV (one row each, in the list's order), for the
// export button: metres, dB SPL re 1 m in level_unit's band, degrees
// counterclockwise from +x.
export function sourcesCsv(list: Shown[]): string {
  const cell = (v: string | number | undefined) => {
    if (v === undefined || (typeof v === "number" && !Number.isFinite(v))) return "";
    const text = String(v);
    return /[",\n]/.test(text) ? `"${text.replace(/"/g, '""')}"` : text;
  };
  const round = (v: number | undefined, digits: number) => (v === undefined || !Number.isFinite(v) ? undefined : Number(v.toFixed(digits)));
  const header = "rank,x_m,y_m,level_db,level_unit,direction_deg,confidence,probability,uncertainty_m,placement,engines,change";
  const rows = list.map((s, i) =>
    [
      i + 1,
      round(s.x, 3),
      round(s.y, 3),
      round(s.levelDb, 2),
      s.levelDb !== undefined ? s.levelUnit ?? "dB SPL re 1 m" : undefined,
      s.directionRad === undefined ? undefined : round((((s.directionRad * 180) / Math.PI) % 360 + 360) % 360, 1),
      round(s.confidence, 4),
      round(s.probability, 4),
      round(s.uncertaintyM, 3),
      s.placement,
      s.engines?.join(" "),
      s.label || undefined,
    ]
      .map(cell)
      .join(","),
  );
  return [header, ...rows].join("\n") + "\n";
}

// A rose sector's colour on the layer's scale (clamped to it); red on a
// probability layer, whose scale is not in dB.
export function sectorColourOn(scale: ColourScale | null, levelDb: number): string {
  if (!scale || scale.unit === "probability") return "#e53935";
  const t = Math.min(1, Math.max(0, (levelDb - scale.min) / (scale.max - scale.min)));
  const [r, g, b] = colour(t);
  return `rgb(${r},${g},${b})`;
}

// The changes view's colour of each kind of change.
export const kindColour: Record<string, string> = {
  appeared: "#2e7d32",
  disappeared: "#c62828",
  moved: "#ef6c00",
  level_changed: "#6a1b9a",
  unchanged: "#455a64",
  unobserved: "#9e9e9e",
  uncertain: "#bdbdbd",
};
