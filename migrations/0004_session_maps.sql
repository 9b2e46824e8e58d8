-- Per-site engine parameters: a JSON object keyed by engine name ("{}": every
-- engine's defaults, the papers' Table I). Set by a rebuild with parameters.
ALTER TABLE sites ADD COLUMN parameters TEXT NOT NULL DEFAULT '{}';

-- What each session saw, per engine: the cells where it would have heard a
-- source had there been one (MappingEngine::SeenCells), written by the feed
-- in the same transaction as the engine's cells (so a replay after a crash
-- neither loses nor doubles them). A source of an earlier session that a
-- later one saw but did not hear has disappeared.
CREATE TABLE session_seen_cells (
  site_id    INTEGER NOT NULL REFERENCES sites(id),
  engine     TEXT NOT NULL,
  session_id INTEGER NOT NULL REFERENCES sessions(id),
  cell       INTEGER NOT NULL,            -- CellKey::Pack()
  PRIMARY KEY (site_id, engine, session_id, cell)
) WITHOUT ROWID;

-- Each session's sources at its end, from what the session itself heard
-- (MappingEngine::SessionSources; JSON, server/mapping/map_source_json.h),
-- compared between sessions by GET /api/v1/sites/{site}/changes.
CREATE TABLE session_sources (
  site_id    INTEGER NOT NULL REFERENCES sites(id),
  engine     TEXT NOT NULL,
  session_id INTEGER NOT NULL REFERENCES sessions(id),
  commit_id  INTEGER NOT NULL,            -- the session end's
  sources    TEXT NOT NULL,
  PRIMARY KEY (site_id, engine, session_id)
) WITHOUT ROWID;
