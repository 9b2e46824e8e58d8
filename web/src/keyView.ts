// The key under the legend: what each mark on the map means, for the marks
// the list shows now (a rose, a plain marker, the change rings, the robots).
import { $ } from "./dom.js";
import { roseSvg, type RoseSector } from "./rose.js";
import { kindColour, type Shown } from "./shown.js";
import { sectorColour } from "./mapView.js";
import { view } from "./state.js";

const kindWords: Record<string, string> = {
  appeared: "appeared: not there in the first session, heard in the second",
  disappeared: "disappeared: the second session looked there and did not hear it",
  moved: "moved",
  level_changed: "level changed",
  unchanged: "unchanged",
  unobserved: "unobserved: the other session did not look there",
  uncertain: "uncertain: too doubtful to call a change",
};

// A six-sector rose facing up, its front loud and its back unheard.
const exampleSectors: RoseSector[] = [0, 1, 2, 3, 4, 5].map((k) => ({
  fromRad: (k * Math.PI) / 3,
  toRad: ((k + 1) * Math.PI) / 3,
  levelDb: [60, 66, 60, 54, 0, 0][k],
  count: k < 4 ? 10 : 0,
}));

function row(svg: string, text: string): HTMLDivElement {
  const div = document.createElement("div");
  div.innerHTML = svg;
  div.append(document.createTextNode(text));
  return div;
}

export function drawKey(list: Shown[]): void {
  const rows: HTMLDivElement[] = [];
  if (list.some((s) => s.sectors.length))
    rows.push(
      row(
        roseSvg(exampleSectors, 34, { directionRad: Math.PI / 2, colour: (db) => sectorColour(db), rangeDb: view.roseRangeDb }),
        `rose: a wedge per sector, as long as its level over the source's top ${view.roseRangeDb} dB and coloured on the map's scale; grey: never heard from there; the line: the way it faces`,
      ),
    );
  if (list.some((s) => !s.sectors.length && !s.label))
    rows.push(
      row(
        `<svg width="18" height="18"><circle cx="9" cy="9" r="7" fill="#e53935" fill-opacity="0.8" stroke="#000" stroke-width="2"/></svg>`,
        "a source without sectors (no level per direction measured); a thick outline: on a wall; larger: louder or more probable",
      ),
    );
  for (const kind of new Set(list.map((s) => s.label).filter(Boolean)))
    rows.push(
      row(`<svg width="18" height="18"><circle cx="9" cy="9" r="7" fill="none" stroke="${kindColour[kind] ?? "#000"}" stroke-width="3"/></svg>`, kindWords[kind] ?? kind),
    );
  rows.push(row(`<svg width="18" height="18" viewBox="-9 -9 18 18"><path d="M8,0 L-6,-6 L-2,0 L-6,6 Z" fill="#1565c0"/></svg>`, "a robot, pointing where it heads, with its path; grey once its session ended"));
  $("key").replaceChildren(...rows);
}
