#pragma once
// The mapping feed: committed frames go to their site's mapping engines in
// commit order, never on the I/O threads and never delaying an ack (the
// writer only wakes it). An engine that is slow makes its site fall behind
// (site_stats().lag), one that fails on a frame is counted and skipped;
// ingest goes on either way.
//
// Each site has a lane of its own: a thread, a database connection, its
// engines. The feed's own thread only finds which sites have new items
// (storage::Repository::SitesWithItemsAfter) and wakes their lanes, so one
// site whose frames are costly, or whose rebuild runs for minutes, delays
// only itself: the others keep their pace (the operating system shares the
// cores between the lanes' threads). Within a site the order is the commit
// order, as the engines' determinism needs; across sites no order is kept,
// and none is needed (a site's engines see only its own items).
//
// A lane reads what it applies from the database (frames and session ends
// by commit_id, storage::Repository::FeedAfter), so live operation, catching
// up after a crash and rebuilding a site are one code path. Every
// `persist_every` items, when it has caught up, and before a WhenApplied of
// its site is answered, it stores each engine's changed cells, its state and
// the watermark (the last commit_id applied) in one transaction. After a
// SIGKILL each lane starts from its stored watermarks and replays the stored
// frames, so the maps equal those of an undisturbed run, bit for bit (given
// the engines' determinism, mapping_engine.h). With no engines there are no
// lanes; the feed then only answers WhenApplied in commit order.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "common/status.h"
#include "wire/validation.h"
#include "mapping/mapping_engine.h"
#include "server/storage/database.h"
#include "server/storage/repository.h"
#include "server/storage/session_archive.h"

namespace sonomap::ingest {

struct MapFeedOptions {
  mapping::EngineFactory factory;  // the engines of each site; unset: no maps
  int64_t read_batch = 256;        // items per read
  int64_t persist_every = 512;     // items applied between stores
  // How often, in the frames' own time, the site's fused sources are kept
  // for the timeline (storage::Repository::SaveSourceHistory), and at each
  // session's end; 0: never. By frame time, not the wall clock, so that a
  // replay or a rebuild keeps the same points. 30 s: a 10-minute session
  // shows 20 states of the map, and the fusion it costs (every engine's
  // sources, each time) is under a tenth of the stores' at 10 Hz.
  double source_history_interval_s = 30;
  // How each lane opens its connection to the feed's database file.
  storage::DatabaseOptions database_options;
  // Where the sessions' archives are (frame_retention.h): a lane reads an
  // archived session's frames from there when it replays that far back (a
  // rebuild, or an engine new to the site). Empty: the database's path
  // with ".archive" appended.
  std::string archive_dir;
};

struct MapFeedStats {
  int64_t committed = 0;  // the highest commit_id the writer reported
  int64_t applied = 0;    // everything up to here is applied, on every site
  int64_t stored = 0;     // ... and stored
  uint64_t frames_applied = 0, sessions_ended = 0, engine_errors = 0, stores = 0, rebuilds = 0;
  double engine_cpu_s = 0;  // CPU time inside the engines (AddFrame, SeenCells, EndSession), the lanes' clocks
  int64_t lag() const { return committed - applied; }
};

// One site's lane, for /metrics.
struct MapFeedSiteStats {
  int64_t site_id = 0;
  std::string site;
  bool behind = false;        // items committed that the lane has not applied
  // While behind: how long ago the server received the newest frame the
  // lane has applied (or, before its first, since it fell behind); else 0.
  double lag_s = 0;
  uint64_t frames_applied = 0, engine_errors = 0;
  double engine_cpu_s = 0;
  bool rebuilding = false;
};

class MapFeed {
 public:
  // Takes its own connection (the lanes open theirs on the same file, with
  // options.database_options); starts a lane for every stored site, which
  // loads its engines and their stored state, then catches up from the
  // stored frames.
  static Result<std::unique_ptr<MapFeed>> Start(std::unique_ptr<storage::Database> db, MapFeedOptions options);
  ~MapFeed();  // Stop(true)
  MapFeed(const MapFeed&) = delete;
  MapFeed& operator=(const MapFeed&) = delete;

  // The writer committed up to `commit_id` (FrameWriter::SetCommitListener).
  void Notify(int64_t commit_id);
  // `done` runs on a feed thread once everything up to `commit_id` is
  // applied and stored: of one site (what a session's end waits for), or of
  // every site without one.
  void WhenApplied(int64_t commit_id, std::function<void()> done);
  void WhenApplied(int64_t commit_id, int64_t site_id, std::function<void()> done);
  // Recomputes a site's maps from its stored frames, in commit order, on the
  // site's lane (the other sites go on); `done` gets the outcome. The
  // frames of archived sessions are read from their archives; when one is
  // missing or not of its recorded size the rebuild is refused, naming it,
  // before anything changes. Stop
  // cancels a rebuild in progress: it ends with an error, and the site's
  // maps are computed again from its frames at the next start.
  void Rebuild(int64_t site_id, std::function<void(const Status&)> done);
  // The same, optionally with new engine parameters for the site (stored with
  // the rebuild; validate them first: mapping::ValidateEngineParameters), and
  // progress in [0, 1] on the lane's thread.
  struct RebuildRequest {
    int64_t site_id = 0;
    std::optional<std::string> parameters;
    std::function<void(double fraction)> progress;
    std::function<void(const Status&)> done;
  };
  void Rebuild(RebuildRequest request);
  // Called on the site's lane after each item is applied (live, catching up
  // or rebuilding): what the viewer's channel needs to know of it. Lanes call
  // it concurrently; it must be quick and thread-safe: the lane waits for it.
  struct AppliedItem {
    int64_t site_id = 0, session_id = 0, commit_id = 0;
    std::string robot;
    bool end = false;               // a session's end, not a frame
    bool rebuild = false;           // applied by a rebuild (every cell may change)
    uint64_t seq = 0;
    int64_t received_at_ns = 0;     // when the frame reached the server (Unix ns)
    std::optional<Pose2> pose;      // the frame's, when it decoded
    double time_unix_s = 0;
    std::vector<std::string> changed_engines;  // engines whose cells this item changed
  };
  using ItemListener = std::function<void(const AppliedItem&)>;
  void SetItemListener(ItemListener listener);

  // The sources of a site's engine (or "fused": theirs as one,
  // mapping/source_fusion.h) as of the last store (what is durable), from
  // any thread; nullopt when the site has no such engine yet.
  std::optional<mapping::MapSnapshot> Sources(int64_t site_id, const std::string& engine) const;

  // Runs `fn` on the site's lane with its engine of that name (null when
  // there is none), between items: it sees the map as applied so far.
  // Returns false when the lane did not get to it within `timeout` (busy
  // rebuilding, or stopped); `fn` may then still run later, so it must own
  // what it writes to.
  using EngineQuery = std::function<void(const mapping::MappingEngine* engine)>;
  bool Query(int64_t site_id, const std::string& engine, EngineQuery fn, std::chrono::milliseconds timeout);

  // Every engine of the site has applied and stored every item up to
  // `commit_id` (what the retention waits for before it archives a session).
  bool Stored(int64_t site_id, int64_t commit_id) const;

  // Ends the threads. flush = false drops what is applied but not stored, as
  // a crash would (for tests of recovery).
  void Stop(bool flush = true);
  MapFeedStats stats() const;
  std::vector<MapFeedSiteStats> site_stats() const;

 private:
  struct PendingQuery {
    std::string engine;
    EngineQuery fn;
    std::shared_ptr<std::promise<void>> done;
  };
  // A site's engines and what they have applied. Its thread alone touches
  // the engines, the connection and the fields above `// under mutex_`.
  // One engine of a site and what the lane keeps for it between stores.
  struct EngineSlot {
    std::unique_ptr<mapping::MappingEngine> engine;
    int64_t watermark = 0;      // the last commit_id applied, as stored or since
    mapping::ChangeSet dirty;   // the cells changed since the last store
    // The blocks (mapping::SeenBlock) each session saw since the last store,
    // with their least levels; and the levels already written (a cache: a
    // row only ever takes a lesser level).
    std::map<int64_t, mapping::SeenBlocks> session_seen;
    std::map<int64_t, std::unordered_map<int64_t, float>> seen_written;
  };
  struct Lane {
    int64_t site_id = 0;
    std::unique_ptr<storage::Database> db;
    std::unique_ptr<storage::Repository> repository;
    std::unique_ptr<storage::SiteFeed> feed;  // the site's items, archived ones included
    mapping::SiteContext context;
    std::vector<EngineSlot> engines;          // the site's engines, in the factory's order
    struct Snapshot {
      size_t engine;  // engines.size(): the fused answer
      int64_t session_id, commit_id;
      std::string sources_json;
    };
    std::vector<Snapshot> snapshots;          // session ends since the last store
    // The site's fused sources at points of its history, since the last
    // store; the next frame time (Unix ns) that takes one, and the item of
    // the last one stored (a replay takes none up to there).
    std::vector<storage::Repository::SourceHistoryRow> history;
    int64_t history_due_ns = 0, history_stored_commit = 0;
    bool touched = false;                     // applied anything since the last store
    std::map<int64_t, std::shared_ptr<const sensor::SessionShape>> shapes;  // by session
    std::unordered_set<int64_t> refused_sessions;  // whose refused frames were logged
    mapping::SeenLevels seen;                       // one frame's, reused (cleared) frame to frame
    mapping::SeenLevels seen_blocks;                // the same by SeenBlock, reused
    bool rebuilding_now = false;
    int64_t since_store = 0;

    // under mutex_
    std::string name;
    bool loaded = false;
    int64_t target = 0;   // the highest commit_id of this site's items found so far
    int64_t applied = 0;  // every item of the site up to here is applied
    int64_t stored = 0;   // ... and stored
    int64_t behind_since_ns = 0, last_received_ns = 0;
    uint64_t frames_applied = 0, sessions_ended = 0, engine_errors = 0, stores = 0, rebuilds = 0;
    double engine_cpu_s = 0;
    bool rebuilding = false;
    std::deque<RebuildRequest> rebuild_requests;
    std::deque<PendingQuery> queries;
    std::condition_variable wake;
    std::thread thread;
  };
  MapFeed(std::unique_ptr<storage::Database> db, MapFeedOptions options);
  // The site's lane, started when new (under mutex_).
  Lane& LaneFor(int64_t site_id);
  void LaneLoop(Lane& lane);
  Status LoadSite(Lane& lane, bool fresh);
  // One item to every engine of the site (skip_applied: not to those whose
  // watermark is past it); returns the errors.
  uint64_t ApplyToSite(Lane& lane, const storage::FeedItem& item, bool skip_applied);
  mapping::FrameOrigin OriginOf(Lane& lane, const storage::FeedItem& item);
  Status Store(Lane& lane);
  // Every engine's sources and note, and theirs fused (the last, kFusedMethod).
  static std::vector<std::pair<std::string, mapping::MapSnapshot>> Published(const Lane& lane);
  void DoRebuild(Lane& lane, const RebuildRequest& request);
  void RunQueries(Lane& lane);
  // Everything up to here is applied (&Lane::applied) or stored
  // (&Lane::stored) on every site (under mutex_).
  int64_t Everywhere(int64_t Lane::*position) const;
  bool StoredOn(int64_t site_id, int64_t commit_id) const;
  std::string ArchiveDir() const;
  void AnswerWaiters();
  void Loop();

  std::unique_ptr<storage::Database> db_;
  storage::Repository repository_;
  const MapFeedOptions options_;

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  int64_t committed_ = 0;   // the highest commit_id the writer reported
  int64_t discovered_ = 0;  // every site's items up to here are given to its lane
  bool waiters_changed_ = false;
  struct Waiter {
    int64_t commit_id, site_id;  // site 0: every site
    std::function<void()> done;
  };
  std::vector<Waiter> waiters_;
  std::map<int64_t, std::unique_ptr<Lane>> lanes_;
  ItemListener item_listener_;
  std::map<std::pair<int64_t, std::string>, mapping::MapSnapshot> published_;
  bool stopping_ = false, flush_on_stop_ = true, stopped_ = false;
  bool lanes_stopping_ = false;  // set once the dispatcher has ended
  std::atomic<bool> cancel_rebuilds_{false};
  std::thread thread_;
};

}  // namespace sonomap::ingest
