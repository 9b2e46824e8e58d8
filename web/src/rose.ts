// A source's directivity rose: its T sectors as wedges of a polar plot, the
// radius following each sector's level, unobserved sectors greyed. World
// angles are counterclockwise from +x; SVG's y points down, so a world angle
// a is drawn at (cos a, -sin a).

export interface RoseSector {
  fromRad: number;
  toRad: number;
  levelDb: number;
  count: number; // 0: never observed
}

export interface RoseWedge {
  path: string;
  observed: boolean;
  levelDb: number;
}
// The server's policy (MapLayer.rose_range_db, mapping/colour_policy.h), for
// a rose drawn before any layer has said it.
export const kRoseRangeDb = 15;

// Wedges in a square of `size` px; the loudest observed sector reaches the
// rim, one `rangeDb` below it (or quieter) the inner ring at 25 %.
export function roseWedges(sectors: RoseSector[], size: number, rangeDb = kRoseRangeDb): RoseWedge[] {
  const c = size / 2;
  const rim = size / 2 - 1;
  const observed = sectors.filter((s) => s.count > 0 && Number.isFinite(s.levelDb));
  const top = observed.length ? Math.max(...observed.map((s) => s.levelDb)) : 0;
  return sectors.map((s) => {
    const seen = s.count > 0 && Number.isFinite(s.levelDb);
    const t = seen ? Math.max(0, Math.min(1, 1 - (top - s.levelDb) / rangeDb)) : 1;
    const r = seen ? rim * (0.25 + 0.75 * t) : rim;
    let to = s.toRad;
    while (to <= s.fromRad) to += 2 * Math.PI;
    const large = to - s.fromRad > Math.PI ? 1 : 0;
    const x0 = c + r * Math.cos(s.fromRad);
    const y0 = c - r * Math.sin(s.fromRad);
    const x1 = c + r * Math.cos(to);
    const y1 = c - r * Math.sin(to);
    // Counterclockwise in the world is sweep-flag 0 in SVG's flipped y.
    const path = `M${c.toFixed(2)},${c.toFixed(2)} L${x0.toFixed(2)},${y0.toFixed(2)} A${r.toFixed(2)},${r.toFixed(2)} 0 ${large} 0 ${x1.toFixed(2)},${y1.toFixed(2)} Z`;
    return { path, observed: seen, levelDb: s.levelDb };
  });
}

// The rose as an SVG document fragment; `colour(t)` colours observed wedges
// by level (t in [0, 1] over the map's scale, given by `levelT`).
export function roseSvg(
  sectors: RoseSector[],
  size: number,
  opts: { directionRad?: number; colour?: (levelDb: number) => string; rangeDb?: number } = {},
): string {
  const wedges = roseWedges(sectors, size, opts.rangeDb);
  const c = size / 2;
  const parts = [`<svg xmlns="http://www.w3.org/2000/svg" width="${size}" height="${size}" viewBox="0 0 ${size} ${size}" class="rose">`];
  parts.push(`<circle cx="${c}" cy="${c}" r="${c - 1}" fill="rgba(255,255,255,0.55)" stroke="#555" stroke-width="0.7"/>`);
  for (const w of wedges) {
    const fill = w.observed ? (opts.colour ? opts.colour(w.levelDb) : "#d33") : "#bbb";
    const cls = w.observed ? "sector observed" : "sector unobserved";
    parts.push(`<path class="${cls}" d="${w.path}" fill="${fill}" fill-opacity="${w.observed ? 0.85 : 0.45}" stroke="#333" stroke-width="0.5"/>`);
  }
  if (opts.directionRad !== undefined && Number.isFinite(opts.directionRad)) {
    const x = c + (c - 1) * Math.cos(opts.directionRad);
    const y = c - (c - 1) * Math.sin(opts.directionRad);
    parts.push(`<line class="direction" x1="${c}" y1="${c}" x2="${x.toFixed(2)}" y2="${y.toFixed(2)}" stroke="#000" stroke-width="1.5"/>`);
  }
  parts.push(`<circle cx="${c}" cy="${c}" r="2" fill="#000"/></svg>`);
  return parts.join("");
}
