-- The mapping engines' feed (server/ingest/map_feed.h). Every committed
-- frame and every session end gets a commit_id from one counter: the order
-- in which a site's engines see them, live, after a crash and in a rebuild.

ALTER TABLE frames ADD COLUMN commit_id INTEGER;
WITH ordered AS (
  SELECT session_id, seq, ROW_NUMBER() OVER (ORDER BY received_at_ns, session_id, seq) AS n FROM frames
)
UPDATE frames SET commit_id = ordered.n FROM ordered
 WHERE frames.session_id = ordered.session_id AND frames.seq = ordered.seq;
CREATE UNIQUE INDEX frames_by_commit ON frames(commit_id);

-- A session's end, in the same order (NULL while open).
ALTER TABLE sessions ADD COLUMN closed_at_commit INTEGER;
UPDATE sessions SET closed_at_commit = (SELECT COALESCE(MAX(commit_id), 0) FROM frames) + id
 WHERE status = 'closed';

-- Per site and engine: what is not per cell, and the watermark (the last
-- commit_id applied), written in the same transaction as the cells.
CREATE TABLE engine_state (
  site_id   INTEGER NOT NULL REFERENCES sites(id),
  engine    TEXT NOT NULL,
  watermark INTEGER NOT NULL,
  state     BLOB NOT NULL,
  PRIMARY KEY (site_id, engine)
) WITHOUT ROWID;

-- Sparse cells: only those an engine ever changed (CellKey::Pack()).
CREATE TABLE engine_cells (
  site_id INTEGER NOT NULL REFERENCES sites(id),
  engine  TEXT NOT NULL,
  cell    INTEGER NOT NULL,
  data    BLOB NOT NULL,
  PRIMARY KEY (site_id, engine, cell)
) WITHOUT ROWID;

-- Superseded by engine_cells before any engine wrote to it.
DROP TABLE map_cells;
