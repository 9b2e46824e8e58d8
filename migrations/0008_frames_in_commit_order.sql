-- Frames are kept in commit order (the feed's commit_id is the rowid), so
-- that each new frame goes at the end of the table's b-tree however many
-- robots stream at once: SQLite then fills a page before it starts the
-- next. Keyed by (session_id, seq), as before, the frames of 50 robots
-- landed in 50 places of the tree and split its pages half full (3.2 KB
-- of pages for a frame of 2.1 KB). A (session, seq) stays unique: the
-- index below refuses a second copy as the primary key did. Nothing else
-- about a frame changes; every reader's query is the same.
CREATE TABLE frames_in_commit_order (
  commit_id      INTEGER PRIMARY KEY,   -- the feed's order (0002_map_feed.sql)
  session_id     INTEGER NOT NULL REFERENCES sessions(id),
  seq            INTEGER NOT NULL,
  time_unix_ns   INTEGER NOT NULL,
  received_at_ns INTEGER NOT NULL,
  payload        BLOB NOT NULL,          -- sonomap.v1.Frame, as payload_codec says
  payload_codec  INTEGER NOT NULL DEFAULT 0  -- 0007_frame_payload_codec.sql
);
INSERT INTO frames_in_commit_order (commit_id, session_id, seq, time_unix_ns, received_at_ns, payload, payload_codec)
  SELECT commit_id, session_id, seq, time_unix_ns, received_at_ns, payload, payload_codec FROM frames ORDER BY commit_id;
DROP TABLE frames;
ALTER TABLE frames_in_commit_order RENAME TO frames;
CREATE UNIQUE INDEX frames_by_session ON frames(session_id, seq);
