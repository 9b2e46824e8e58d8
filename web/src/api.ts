// The REST calls the viewer makes (server/api/openapi.json has them all).

export interface Site {
  name: string;
  resolution: number;
  width: number;
  height: number;
  shard?: string; // the server that holds it, behind a proxy in front of several
  shard_unreachable?: string; // why that server does not answer now
}

export interface Session {
  id: number;
  robot: string;
  started_at: string;
  ended_at: string | null;
  status: string;
  frame_count: number;
}

export interface RestSector {
  from_deg: number;
  to_deg: number;
  level_db: number | null;
  count: number;
}

export interface RestSource {
  id: string;
  method: string;
  x: number;
  y: number;
  level_db?: number | null;
  direction_deg?: number | null;
  sectors?: RestSector[];
  confidence: number;
  probability?: number;
  on_wall?: boolean;
  uncertainty_m?: number;
  placement?: string;
  engines?: string[];
  level_unit?: string;
  first_session?: number | null;
  last_session?: number | null;
}

export interface TimelineFrame {
  seq: number;
  t_s: number;
  x: number;
  y: number;
  heading_deg: number;
  peaks: { azimuth_deg: number; over_median_db: number }[];
}
export interface Timeline {
  session: number;
  robot: string;
  method: string | null;
  duration_s: number;
  frame_count: number;
  every_nth_frame: number;
  frames: TimelineFrame[];
  // The site's fused sources as the map showed them, each from the frame
  // from_seq on (0: as the map stood when the session began).
  sources_history: { from_seq: number; t_s: number; sources: RestSource[] }[];
}

export interface Change {
  kind: string;
  from: RestSource | null;
  to: RestSource | null;
  distance_m?: number | null;
  level_change_db?: number | null;
}

export class HttpError extends Error {
  constructor(
    readonly status: number,
    message: string,
  ) {
    super(message);
  }
}

async function getJson<T>(path: string): Promise<T> {
  const response = await fetch(path, { credentials: "same-origin" });
  const text = await response.text();
  if (!response.ok) {
    let message = text;
    try {
      message = (JSON.parse(text) as { error?: string }).error ?? text;
    } catch {
      // not JSON: the text as it came
    }
    throw new HttpError(response.status, `${path}: ${response.status} ${message}`);
  }
  return JSON.parse(text) as T;
}

const site = (name: string) => `/api/v1/sites/${encodeURIComponent(name)}`;

export const api = {
  whoami: () => getJson<{ auth: boolean; signed_in: boolean; role?: string }>("/api/v1/whoami"),
  async login(token: string): Promise<void> {
    const response = await fetch("/api/v1/login", {
      method: "POST",
      credentials: "same-origin",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ token }),
    });
    if (!response.ok) {
      const body = (await response.json().catch(() => ({}))) as { error?: string };
      throw new HttpError(response.status, body.error ?? `sign-in failed (${response.status})`);
    }
  },
  logout: () => fetch("/api/v1/logout", { method: "POST", credentials: "same-origin" }),
  sites: () => getJson<Site[]>("/api/v1/sites"),
  sessions: (name: string) => getJson<Session[]>(`${site(name)}/sessions`),
  // `minConfidence`: REST's min_confidence (by default 0.5 for fused, whose
  // doubtful sources it leaves out, and 0 for an engine).
  sourcesUrl: (name: string, method: string, session?: number, minConfidence?: number) =>
    `${site(name)}/sources?method=${encodeURIComponent(method)}${session ? `&session=${session}` : ""}` +
    (minConfidence === undefined ? "" : `&min_confidence=${minConfidence}`),
  sources: (name: string, method: string, session?: number, minConfidence?: number) =>
    getJson<RestSource[]>(api.sourcesUrl(name, method, session, minConfidence)),
  // ?site= routes it through a proxy in front of several servers (deploy/shards/).
  timeline: (site: string, session: number) =>
    getJson<Timeline>(`/api/v1/sessions/${session}/timeline?site=${encodeURIComponent(site)}`),
  layerPngUrl: (name: string, engine: string, layer: string) =>
    `${site(name)}/layers/${encodeURIComponent(engine)}.png${engine === "intensity" && layer ? `?sector=${encodeURIComponent(layer)}` : ""}`,
  geojsonUrl: (name: string, method: string) => `${site(name)}/sources.geojson?method=${encodeURIComponent(method)}`,
  rosExportUrl: (name: string) => `${site(name)}/export/ros`,
  changes: (name: string, method: string, from: number, to: number) =>
    getJson<{ changes: Change[] }>(`${site(name)}/changes?method=${encodeURIComponent(method)}&from_session=${from}&to_session=${to}`),
};
