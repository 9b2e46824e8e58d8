// How the viewer writes numbers: units always shown, angles in degrees
// counterclockwise from +x as the REST API gives them.

export const deg = (rad: number): number => ((rad * 180) / Math.PI + 360) % 360;

export function formatAngle(rad: number | undefined): string {
  return rad === undefined || !Number.isFinite(rad) ? "–" : `${deg(rad).toFixed(0)}°`;
}

// A level radiated re 1 m: dB SPL (its band is said once, beside the list
// or in the details: the level_unit REST gives).
export function formatLevel(db: number | undefined): string {
  return db === undefined || !Number.isFinite(db) ? "–" : `${db.toFixed(1)} dB SPL`;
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

// Times with their zone, never the browser's locale alone: the browser's
// zone or UTC (the header's choice), as 2026-12-15 06:11:20 UTC.
export type TimeZoneChoice = "local" | "utc";
export function formatTime(iso: string | null | undefined, zone: TimeZoneChoice = "local"): string {
  if (!iso) return "–";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  const parts = new Intl.DateTimeFormat("en-GB", {
    timeZone: zone === "utc" ? "UTC" : undefined,
    year: "numeric",
    month: "2-digit",
    day: "2-digit",
    hour: "2-digit",
    minute: "2-digit",
    second: "2-digit",
    hourCycle: "h23",
    timeZoneName: "short",
  }).formatToParts(d);
  const part = (type: string) => parts.find((p) => p.type === type)?.value ?? "";
  const name = zone === "utc" ? "UTC" : part("timeZoneName");
  return `${part("year")}-${part("month")}-${part("day")} ${part("hour")}:${part("minute")}:${part("second")} ${name}`;
}
