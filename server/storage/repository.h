#pragma once
// The server's records over a Database: sites (a named prior map), robots,
// sessions, and frames stored once per (session, seq).

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/status.h"
#include "server/storage/database.h"

namespace sonomap::storage {

struct SiteRecord {
  int64_t id = 0;
  std::string name;
  std::string map_sha256;
  double resolution = 0, origin_x = 0, origin_y = 0;
  int64_t width = 0, height = 0;
  int64_t created_at_ns = 0;
};

struct SessionRecord {
  int64_t id = 0;
  std::string site, robot;
  int64_t started_at_ns = 0;
  std::optional<int64_t> ended_at_ns;
  std::string status;     // open | closed | abandoned (closed by the server, idle)
  int64_t frame_count = 0;  // distinct frames stored
  int64_t last_seq = 0;     // highest stored seq (0: none)
  int64_t site_id = 0;
  std::optional<int64_t> closed_at_commit;  // its end's place in the feed's order
  bool archived = false;  // its frames are in its archive (SessionArchive), not in the frames table
};

// A session whose frames left the frames table for a frames file
// (migrations/0009_session_archives.sql; the policy: server/ingest/frame_retention.h).
struct SessionArchive {
  int64_t session_id = 0, site_id = 0;
  std::string path;  // relative to the archive directory
  int64_t frame_count = 0, last_seq = 0, first_commit = 0, last_commit = 0;
  std::string commit_ids;  // every frame's commit_id in seq order (EncodeCommitIds)
  int64_t bytes = 0;
  std::string sha256;
  int64_t archived_at_ns = 0;
};
// The commit_ids of a session's frames, increasing, as the varints of their
// differences (1 or 2 bytes a frame where a fleet's frames interleave), and
// back; a blob that does not decode to `count` increasing ids is an error.
std::string EncodeCommitIds(const std::vector<int64_t>& ids);
Result<std::vector<int64_t>> DecodeCommitIds(const std::string& bytes, int64_t count);

struct FrameRow {
  int64_t session_id = 0;
  int64_t seq = 0;
  int64_t time_unix_ns = 0;
  int64_t received_at_ns = 0;
  std::string payload;  // serialized sonomap.v1.Frame
  int64_t commit_id = 0;  // set when stored (the feed's order); 0 before
};

// One step of a site's history in commit order, for the mapping feed: a
// frame, or the end of a session (end = true, no payload).
struct FeedItem {
  int64_t commit_id = 0;
  int64_t site_id = 0;
  int64_t session_id = 0;
  std::string robot;
  bool end = false;
  int64_t seq = 0;
  std::string payload;
  int64_t received_at_ns = 0;  // frames: when the server received it (Unix ns); ends: 0
};

// What the feed stored for one engine of one site.
struct EngineRecord {
  int64_t watermark = 0;  // the last commit_id applied (0: none)
  std::string state;
  std::vector<std::pair<int64_t, std::string>> cells;  // (packed cell key, bytes)
};

struct NewSite {
  std::string name;
  std::string map;  // serialized sonomap.v1.OccupancyGridMap
  double resolution = 0, origin_x = 0, origin_y = 0;
  int64_t width = 0, height = 0;
};

class Repository {
 public:
  explicit Repository(Database& db) : db_(db) {}

  // The site called `site.name`, created with this map if new. An existing
  // site whose map differs (SHA-256 of the serialized map) is an error.
  Result<SiteRecord> FindOrCreateSite(const NewSite& site, int64_t now_ns);
  Result<std::vector<SiteRecord>> ListSites();
  Result<std::optional<SiteRecord>> FindSite(const std::string& name);

  Result<int64_t> FindOrCreateRobot(const std::string& name, int64_t now_ns);
  // `now_ns` (server clock) starts the idle time; -1 = now.
  Result<int64_t> CreateSession(int64_t site_id, int64_t robot_id, int64_t started_at_ns, const std::string& hello,
                                int64_t now_ns = -1);
  // The session was active at `now_ns`. With `reopen` (a resume), an
  // abandoned one is reopened (status open; the end the feed saw stays in
  // its history); without, only an open session is touched.
  Status TouchSession(int64_t session_id, int64_t now_ns, bool reopen);
  // Closes, as abandoned, every open session idle since before `cutoff_ns`
  // except those in `live` (a connection holds them). Returns their ids.
  Result<std::vector<int64_t>> AbandonIdleSessions(int64_t cutoff_ns, const std::vector<int64_t>& live);
  // Closes the session; its end takes the next commit_id (returned).
  Result<int64_t> CloseSession(int64_t session_id, int64_t ended_at_ns);
  Result<std::optional<SessionRecord>> GetSession(int64_t session_id);
  Result<std::vector<SessionRecord>> ListSessions(const std::string& site);

  // Stores the frames in one transaction, each new one with the next
  // commit_id (set in `frames`); a (session, seq) already stored is left as
  // it is, and is a conflict when its payload differs. Returns how many were
  // new; `outcomes`, when given, gets one per frame.
  enum class FrameOutcome { kStored, kDuplicate, kConflict };
  Result<int64_t> InsertFrames(std::vector<FrameRow>& frames, std::vector<FrameOutcome>* outcomes = nullptr);
  // The highest commit_id given so far (0: none).
  Result<int64_t> LastCommitId();

  // The sites with frames or session ends committed after `after`, each with
  // its highest such commit_id, by site id (the mapping feed's dispatch).
  Result<std::vector<std::pair<int64_t, int64_t>>> SitesWithItemsAfter(int64_t after);
  // The feed: up to `limit` items with commit_id > `after`, in commit order,
  // of every site or of one.
  Result<std::vector<FeedItem>> FeedAfter(int64_t after, int64_t limit, std::optional<int64_t> site_id = std::nullopt);
  // The site's prior map (serialized sonomap.v1.OccupancyGridMap).
  Result<std::string> SiteMap(int64_t site_id);
  // The same, decoded: the grid the site's maps are made on.
  Result<OccupancyGrid> SiteGrid(int64_t site_id);
  Result<std::vector<SiteRecord>> SitesById();

  // Engine state. Save writes the changed cells (empty bytes: delete), the
  // state and the watermark; call it inside one transaction (Begin/Commit)
  // so that the cells and the watermark always agree.
  Result<std::optional<EngineRecord>> LoadEngine(int64_t site_id, const std::string& engine);
  Status SaveEngine(int64_t site_id, const std::string& engine, int64_t watermark, const std::string& state,
                    const std::vector<std::pair<int64_t, std::string>>& cells);
  // Every engine's cells, state and session records of the site (a rebuild).
  Status DeleteEngines(int64_t site_id);
  // The cells each session saw (migrations/0004_session_maps.sql) with the
  // least level a source there needed to be heard (dB re 1 m; nothing: any
  // source, migrations/0005_seen_levels.sql); adding a cell already there
  // keeps it once, at the lesser level. SeenCells is sorted by cell.
  struct SeenCell {
    int64_t cell = 0;
    std::optional<double> least_level_db;
  };
  Status AddSeenCells(int64_t site_id, const std::string& engine, int64_t session_id, const std::vector<SeenCell>& cells);
  Result<std::vector<SeenCell>> SeenCells(int64_t site_id, const std::string& engine, int64_t session_id);
  Status SaveSessionSources(int64_t site_id, const std::string& engine, int64_t session_id, int64_t commit_id,
                            const std::string& sources_json);
  // (session id, sources JSON) of every ended session of the site, by session id.
  Result<std::vector<std::pair<int64_t, std::string>>> SessionSources(int64_t site_id, const std::string& engine);
  // The site's fused sources at points of its history
  // (migrations/0006_source_history.sql).
  struct SourceHistoryRow {
    int64_t commit_id = 0, next_due_ns = 0;
    std::string sources_json;
  };
  Status SaveSourceHistory(int64_t site_id, const SourceHistoryRow& row);
  // The rows from `first_commit` to `last_commit`, and before them the last
  // one older (the map as it stood at first_commit), by commit_id.
  Result<std::vector<SourceHistoryRow>> SourceHistory(int64_t site_id, int64_t first_commit, int64_t last_commit);
  // The newest row (its sources left empty); nullopt before the first.
  Result<std::optional<SourceHistoryRow>> LastSourceHistory(int64_t site_id);
  // The Hello a session was opened with (without its token).
  Result<std::string> SessionHello(int64_t session_id);
  // The site's engine parameters (a JSON object keyed by engine name).
  Result<std::string> SiteParameters(int64_t site_id);
  Status SetSiteParameters(int64_t site_id, const std::string& parameters_json);
  Status Begin() { return db_.Exec("BEGIN IMMEDIATE"); }
  // A read transaction: the reads until Commit see one state of the file.
  Status BeginRead() { return db_.Exec("BEGIN DEFERRED"); }
  Status Commit() { return db_.Exec("COMMIT"); }
  void Rollback() { (void)db_.Exec("ROLLBACK"); }
  Result<int64_t> LastSeq(int64_t session_id);
  // Frames of a session in seq order (for rebuilding maps).
  Result<std::vector<FrameRow>> Frames(int64_t session_id, int64_t after_seq = 0, int64_t limit = 1000);

  // The retention (server/ingest/frame_retention.h). The site's closed
  // sessions with frames, not archived yet, that were last heard from before
  // `heard_before_ns`, by id from after `after_session_id`, at most `limit`.
  Result<std::vector<SessionRecord>> SessionsToArchive(int64_t site_id, int64_t heard_before_ns, int64_t after_session_id,
                                                       int64_t limit);
  // Records the archive. From then on the session's frames are read from it
  // (FeedAfter leaves out any still in the table) and may be deleted.
  Status AddSessionArchive(const SessionArchive& archive);
  // Deletes up to `limit` of an archived session's frames from the table;
  // returns how many (0: none left). Refused for a session not archived.
  Result<int64_t> DeleteArchivedFrames(int64_t session_id, int64_t limit);
  // Archived sessions that still have frames in the table (a deletion cut
  // short by a stop), by session id.
  Result<std::vector<int64_t>> ArchivedSessionsWithFrames();
  // The site's archives whose frames go past `after_commit`, by first_commit
  // (without commit_ids unless `with_commit_ids`).
  Result<std::vector<SessionArchive>> SiteArchives(int64_t site_id, int64_t after_commit, bool with_commit_ids);
  Result<std::optional<SessionArchive>> GetSessionArchive(int64_t session_id);
  // Gives back up to `pages` free pages to the file system (a database made
  // with auto_vacuum=INCREMENTAL; otherwise they stay free for new rows).
  // Returns the free pages left.
  Result<int64_t> IncrementalVacuum(int64_t pages);
  Result<int64_t> FreePages();
  // The database gives pages back on IncrementalVacuum (auto_vacuum=INCREMENTAL).
  Result<bool> VacuumsIncrementally();

 private:
  Result<int64_t> NextCommitId();
  Database& db_;
  int64_t next_commit_id_ = 0;  // 0: not read yet
};

}  // namespace sonomap::storage
