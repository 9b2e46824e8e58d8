-- Per-site engine parameters: a JSON object keyed by engine name ("{}": every
-- engine's defaults, the papers' Table I). Set by a rebuild with parameters.
ALTER TABLE sites ADD COLUMN parameters TEXT NOT NULL DEFAULT '{}';

-- What each session observed, per engine, written by the feed in the same
-- transaction as the engine's cells (so a replay after a crash neither loses
-- nor doubles them): kind 0, the cells its frames updated (what it heard);
-- kind 1, the cells it saw, where it could have heard a source had there
-- been one (MappingEngine::SeenCells).
CREATE TABLE session_cells (
  site_id    INTEGER NOT NULL REFERENCES sites(id),
  engine     TEXT NOT NULL,
  session_id INTEGER NOT NULL REFERENCES sessions(id),
  kind       INTEGER NOT NULL CHECK (kind IN (0, 1)),
  cell       INTEGER NOT NULL,            -- CellKey::Pack()
  PRIMARY KEY (site_id, engine, session_id, kind, cell)
) WITHOUT ROWID;

-- Each session's sources at its end, from the cells it updated (JSON,
-- server/mapping/map_source_json.h): what that session heard, compared
-- between sessions by GET /api/v1/sites/{site}/changes.
CREATE TABLE session_sources (
  site_id    INTEGER NOT NULL REFERENCES sites(id),
  engine     TEXT NOT NULL,
  session_id INTEGER NOT NULL REFERENCES sessions(id),
  commit_id  INTEGER NOT NULL,            -- the session end's
  sources    TEXT NOT NULL,
  PRIMARY KEY (site_id, engine, session_id)
) WITHOUT ROWID;
