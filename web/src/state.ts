// What the viewer shows, shared by its views (one object, so that every
// module reads and sets the same fields), and the URL hash that bookmarks
// it: #site=hall&map=intensity/max.
import type { Change, RestSource, Session } from "./api.js";
import type { TimeZoneChoice } from "./format.js";
import type { LayerModel } from "./layerModel.js";
import { kRoseRangeDb } from "./rose.js";
import type { ViewerSource } from "./gen/sonomap/v1/viewer_pb.js";

// The live map, one ended session's sources, the site's fused sources as
// they stood at a point of a session's timeline, or the changes between two.
export type Mode =
  | { kind: "live" }
  | { kind: "session"; id: number; sources: RestSource[] }
  | { kind: "timeline"; session: number; tS: number; sources: RestSource[] }
  | { kind: "changes"; from: number; to: number; changes: Change[] };

export const view = {
  site: "",
  engine: "intensity",
  layer: "",
  unit: "",
  resolution: 0, // the site's cells, metres
  // The server's colour policy for the shown layer (MapLayer's).
  colourRangeDb: 0,
  roseRangeDb: kRoseRangeDb,
  model: null as LayerModel | null,
  liveSources: [] as ViewerSource[],
  // Whose sources the list shows: the engines fused (REST's default, polled
  // when the live engine's list changes) or the shown map's engine alone.
  sourceChoice: "fused" as "fused" | "engine",
  fusedLive: [] as RestSource[],
  // The fused answer lists the sources more likely right than not; "doubtful
  // too" asks REST for every fused source (min_confidence=0).
  showDoubtful: false,
  mode: { kind: "live" } as Mode,
  selected: null as { x: number; y: number } | null,
  sessions: [] as Session[],
  authOn: false,
  timeZone: (localStorage.getItem("sonomap.timeZone") === "utc" ? "utc" : "local") as TimeZoneChoice,
  filter: "", // the source list's filter
  description: "", // the shown layer's
};

export function sourceMethod(): string {
  return view.sourceChoice === "fused" ? "fused" : view.engine;
}
export function minConfidence(): number | undefined {
  return view.sourceChoice === "fused" && view.showDoubtful ? 0 : undefined;
}

export function readHash(): void {
  const h = new URLSearchParams(location.hash.slice(1));
  view.site = h.get("site") ?? view.site;
  // A map that is not ENGINE/LAYER is asked for as the engine; the server
  // refuses what the site does not have, and the viewer says so.
  const m = h.get("map");
  if (m) [view.engine, view.layer = ""] = m.split("/", 2);
}
export function writeHash(): void {
  const h = new URLSearchParams({ site: view.site, map: `${view.engine}/${view.layer}` });
  history.replaceState(null, "", `#${h.toString()}`);
}
