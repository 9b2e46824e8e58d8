-- Sonomap schema, version 1. The frames table is the source of truth:
-- every map is a function of the stored frames (DESIGN.md).

CREATE TABLE sites (
  id            INTEGER PRIMARY KEY,
  name          TEXT NOT NULL UNIQUE,
  map_sha256    TEXT NOT NULL,          -- hex SHA-256 of the canonical prior map
  resolution    REAL NOT NULL,          -- metres per cell
  origin_x      REAL NOT NULL,          -- metres, world frame
  origin_y      REAL NOT NULL,
  width         INTEGER NOT NULL,       -- cells
  height        INTEGER NOT NULL,
  map           BLOB NOT NULL,          -- sonomap.v1.OccupancyGridMap
  created_at_ns INTEGER NOT NULL        -- Unix ns
);

CREATE TABLE robots (
  id            INTEGER PRIMARY KEY,
  name          TEXT NOT NULL UNIQUE,
  created_at_ns INTEGER NOT NULL
);

CREATE TABLE sessions (
  id            INTEGER PRIMARY KEY,
  site_id       INTEGER NOT NULL REFERENCES sites(id),
  robot_id      INTEGER NOT NULL REFERENCES robots(id),
  started_at_ns INTEGER NOT NULL,       -- the robot's clock, from Hello
  ended_at_ns   INTEGER,                -- set by EndSession
  status        TEXT NOT NULL CHECK (status IN ('open', 'closed')),
  hello         BLOB NOT NULL           -- sonomap.v1.Hello without the token
);
CREATE INDEX sessions_by_site ON sessions(site_id, id);

-- One row per distinct (session, seq): a frame seen twice is stored once.
CREATE TABLE frames (
  session_id     INTEGER NOT NULL REFERENCES sessions(id),
  seq            INTEGER NOT NULL,
  time_unix_ns   INTEGER NOT NULL,
  received_at_ns INTEGER NOT NULL,
  payload        BLOB NOT NULL,         -- sonomap.v1.Frame
  PRIMARY KEY (session_id, seq)
) WITHOUT ROWID;

-- Room for the mapping engines: sparse cells by integer key (OctoMap
-- style), one row per cell and sector, and the detected sources.
CREATE TABLE map_cells (
  site_id   INTEGER NOT NULL REFERENCES sites(id),
  engine    TEXT NOT NULL,              -- intensity | raytrace | triangulate
  cell_x    INTEGER NOT NULL,
  cell_y    INTEGER NOT NULL,
  sector    INTEGER NOT NULL,           -- 0 when the engine has no sectors
  value     REAL NOT NULL,
  variance  REAL NOT NULL,
  updates   INTEGER NOT NULL,
  PRIMARY KEY (site_id, engine, cell_x, cell_y, sector)
) WITHOUT ROWID;

CREATE TABLE sources (
  site_id       INTEGER NOT NULL REFERENCES sites(id),
  engine        TEXT NOT NULL,
  id            INTEGER NOT NULL,
  x             REAL NOT NULL,          -- metres, world frame
  y             REAL NOT NULL,
  level_db      REAL,                   -- radiated level, dB SPL at the reference distance
  direction     REAL,                   -- main radiation direction, radians
  probability   REAL,
  updated_at_ns INTEGER NOT NULL,
  PRIMARY KEY (site_id, engine, id)
) WITHOUT ROWID;
