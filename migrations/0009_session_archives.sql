-- Sessions whose frames left the database for a frames file, once they were
-- older than the site's retention and every engine had mapped them
-- (server/README.md, "Retention"). The session's record, its sources and
-- the maps stay; its frames are in the file at `path` (relative to the
-- server's --archive-dir), and the commit order they had is kept here, so
-- that a rebuild replays them where they stood among the site's other frames.
CREATE TABLE session_archives (
  session_id     INTEGER PRIMARY KEY REFERENCES sessions(id),
  site_id        INTEGER NOT NULL REFERENCES sites(id),
  path           TEXT NOT NULL,      -- SITE/session-ID.frames, a sonomap-frames file
  frame_count    INTEGER NOT NULL,
  last_seq       INTEGER NOT NULL,
  first_commit   INTEGER NOT NULL,   -- the first and last frames' commit_id
  last_commit    INTEGER NOT NULL,
  commit_ids     BLOB NOT NULL,      -- every frame's commit_id, in seq order: varints of the differences
  bytes          INTEGER NOT NULL,   -- the file's size
  sha256         TEXT NOT NULL,      -- hex, of the file
  archived_at_ns INTEGER NOT NULL    -- Unix ns, the server's clock
);
CREATE INDEX session_archives_by_site ON session_archives(site_id, last_commit);
