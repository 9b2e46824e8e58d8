// What the browser tests read (window.__sonomap): how the live view is doing.
export interface ViewerStats {
  snapshots: number;
  deltas: number;
  cellsApplied: number;
  paints: number;
  latenciesMs: number[]; // ingest of a delta's newest frame to its pixels on screen
  loadMs: number | null; // navigation start to the first snapshot's pixels
  marks: Record<string, number>; // when each step of the first load was done, ms since navigation start
  errors: string[];
  mapView: () => { x: number; y: number; zoom: number }; // the map's centre (site metres) and zoom
  setView: (x: number, y: number, zoom: number) => void; // there at once (no animation), then painted
  scrubMs: number[]; // a timeline step: the slider's input to the animation frame that shows it
}
export const stats: ViewerStats = {
  snapshots: 0,
  deltas: 0,
  cellsApplied: 0,
  paints: 0,
  latenciesMs: [],
  loadMs: null,
  marks: {},
  errors: [],
  mapView: () => ({ x: NaN, y: NaN, zoom: NaN }),
  setView: () => undefined,
  scrubMs: [],
};
// The first time each step of the first load is reached.
export const mark = (name: string) => (stats.marks[name] ??= performance.now());
(window as unknown as { __sonomap: ViewerStats }).__sonomap = stats;
