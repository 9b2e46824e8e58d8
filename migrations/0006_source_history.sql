-- The site's fused sources as the map showed them at points of its history,
-- for a session's timeline (GET /api/v1/sessions/{id}/timeline): one row
-- each time the newest frame time the feed has applied reaches the next
-- multiple of its interval (server/ingest/map_feed.h), and one at each
-- session's end. Written by the feed in the same transaction as the
-- engines' cells, so that a replay after a crash neither loses nor doubles
-- them; a rebuild deletes them and writes them anew.
CREATE TABLE site_source_history (
  site_id     INTEGER NOT NULL REFERENCES sites(id),
  commit_id   INTEGER NOT NULL,           -- the item after which the map showed them
  next_due_ns INTEGER NOT NULL,           -- the frame time (Unix ns) of the next row
  sources     TEXT NOT NULL,              -- JSON, mapping/map_source_json.h
  PRIMARY KEY (site_id, commit_id)
) WITHOUT ROWID;
