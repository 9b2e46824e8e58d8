// How the viewer writes numbers: units always shown, angles in degrees
// counterclockwise from +x as the REST API gives them.

export const deg = (rad: number): number => ((rad * 180) / Math.PI + 360) % 360;

export function formatAngle(rad: number | undefined): string {
  return rad === undefined || !Number.isFinite(rad) ? "–" : `${deg(rad).toFixed(0)}°`;
}

export function formatLevel(db: number | undefined): string {
  return db === undefined || !Number.isFinite(db) ? "–" : `${db.toFixed(1)} dB`;
}

export function formatValue(v: number, unit: string): string {
  if (unit === "probability") return v.toFixed(2);
  if (Math.abs(v) >= 100) return v.toFixed(0);
  return v.toFixed(1);
}

// A source marker's size in px, 20-48: by its level re 1 m among the levels
// shown (the loudest largest; 20 dB below it or more, the smallest), or by
// its probability when the engine measures no level.
export function markerSize(levelDb: number | undefined, probability: number | undefined, loudestDb?: number): number {
  if (levelDb !== undefined && Number.isFinite(levelDb)) {
    const top = loudestDb !== undefined && Number.isFinite(loudestDb) ? loudestDb : levelDb;
    return Math.round(20 + 28 * Math.min(1, Math.max(0, 1 - (top - levelDb) / 20)));
  }
  if (probability !== undefined && Number.isFinite(probability)) return Math.round(20 + 28 * Math.min(1, Math.max(0, probability)));
  return 24;
}

export function formatTime(iso: string | null | undefined): string {
  if (!iso) return "–";
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toLocaleString();
}
