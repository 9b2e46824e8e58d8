-- Sessions that go quiet for longer than --session-idle-timeout are closed
-- by the server and marked abandoned (a resume reopens them). The idle time
-- is measured on the server's clock: the last Hello or stored frame.
ALTER TABLE sessions ADD COLUMN last_activity_ns INTEGER NOT NULL DEFAULT 0;
ALTER TABLE sessions ADD COLUMN abandoned INTEGER NOT NULL DEFAULT 0;
UPDATE sessions SET last_activity_ns =
  COALESCE((SELECT MAX(received_at_ns) FROM frames f WHERE f.session_id = sessions.id), 0);
