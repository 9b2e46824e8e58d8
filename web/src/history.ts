// A source across sessions: what each ended session heard at its place
// (its sources at its end, the nearest within kSameSourceM), as a small
// plot of level by session, for the question an operator asks: did it get
// louder? Pure: no DOM (tests/history.test.ts).
import type { RestSource } from "./api.js";

// Two sessions' sources this near are one source (mapping/map_source_json.h).
export const kSameSourceM = 0.5;

export interface HistoryPoint {
  session: number;
  heard: boolean;
  value?: number; // its level (dB SPL re 1 m), else its confidence or probability
}

export function historyOf(x: number, y: number, sessions: { session: number; sources: RestSource[] }[]): HistoryPoint[] {
  return sessions.map(({ session, sources }) => {
    let best: RestSource | undefined;
    let bestD = kSameSourceM;
    for (const s of sources) {
      const d = Math.hypot(s.x - x, s.y - y);
      if (d <= bestD) (best = s), (bestD = d);
    }
    if (!best) return { session, heard: false };
    const value = best.level_db ?? best.probability ?? best.confidence;
    return { session, heard: true, value: value ?? undefined };
  });
}

// The plot as SVG: a point per session (hollow at the foot: not heard
// there), the values joined, the axis in `unit`.
export function historySvg(points: HistoryPoint[], unit: string, width = 300, height = 90): string {
  const heard = points.filter((p) => p.heard && p.value !== undefined) as Required<HistoryPoint>[];
  const left = 36, right = 8, top = 8, bottom = 22;
  const parts = [`<svg xmlns="http://www.w3.org/2000/svg" width="${width}" height="${height}" class="history-plot">`];
  if (!points.length) return parts.concat(`<text x="4" y="20" font-size="11">no ended session yet</text></svg>`).join("");
  let lo = Math.min(...heard.map((p) => p.value));
  let hi = Math.max(...heard.map((p) => p.value));
  if (!heard.length) (lo = 0), (hi = 1);
  if (hi - lo < 2 && unit.startsWith("dB")) (lo -= 1), (hi += 1);
  else if (hi - lo < 1e-6) (lo -= 0.5), (hi += 0.5);
  const px = (i: number) => left + (points.length === 1 ? (width - left - right) / 2 : ((width - left - right) * i) / (points.length - 1));
  const py = (v: number) => top + (height - top - bottom) * (1 - (v - lo) / (hi - lo));
  parts.push(`<line x1="${left}" y1="${top}" x2="${left}" y2="${height - bottom}" stroke="#999"/>`);
  parts.push(`<text x="2" y="${top + 8}" font-size="10">${hi.toFixed(1)}</text><text x="2" y="${height - bottom}" font-size="10">${lo.toFixed(1)}</text>`);
  const line = points.map((p, i) => (p.heard && p.value !== undefined ? `${px(i).toFixed(1)},${py(p.value).toFixed(1)}` : "")).filter(Boolean);
  if (line.length > 1) parts.push(`<polyline points="${line.join(" ")}" fill="none" stroke="#1565c0" stroke-width="1.5"/>`);
  points.forEach((p, i) => {
    const x = px(i).toFixed(1);
    if (p.heard && p.value !== undefined)
      parts.push(`<circle class="heard" cx="${x}" cy="${py(p.value).toFixed(1)}" r="3.5" fill="#1565c0"><title>session ${p.session}: ${p.value.toFixed(1)} ${unit}</title></circle>`);
    else parts.push(`<circle class="not-heard" cx="${x}" cy="${height - bottom}" r="3.5" fill="#fff" stroke="#c62828"><title>session ${p.session}: no source there in its list (heard quieter, or it did not look there)</title></circle>`);
    parts.push(`<text x="${x}" y="${height - 6}" font-size="10" text-anchor="middle">${p.session}</text>`);
  });
  parts.push(`<text x="${width - right}" y="${top + 8}" font-size="10" text-anchor="end">${unit}</text></svg>`);
  return parts.join("");
}
