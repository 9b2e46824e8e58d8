#pragma once
// The mapping feed: committed frames go to their site's mapping engines in
// commit order, on the feed's own thread, never on the I/O threads and never
// delaying an ack (the writer only wakes it). An engine that is slow makes
// the feed fall behind (stats().lag), one that fails on a frame is counted
// and skipped; ingest goes on either way.
//
// The feed reads what it applies from the database (frames and session ends
// by commit_id, storage::Repository::FeedAfter), so live operation, catching
// up after a crash and rebuilding a site are one code path. Every
// `persist_every` items, when it has caught up, and before answering a
// WhenApplied, it stores each touched engine's changed cells, its state and
// the watermark (the last commit_id applied) in one transaction. After a
// SIGKILL it starts from the stored watermarks and replays the stored frames,
// so the maps equal those of an undisturbed run, bit for bit (given the
// engines' determinism, mapping_engine.h). With no engines nothing is read
// back; the feed then only answers WhenApplied in commit order.

#include <condition_variable>
#include <deque>
#include <chrono>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_set>
#include <vector>

#include "common/status.h"
#include "server/mapping/mapping_engine.h"
#include "server/storage/database.h"
#include "server/storage/repository.h"

namespace sonomap::ingest {

struct MapFeedOptions {
  mapping::EngineFactory factory;  // the engines of each site; unset: no maps
  int64_t read_batch = 256;        // items per read
  int64_t persist_every = 512;     // items applied between stores
};

struct MapFeedStats {
  int64_t committed = 0;  // the highest commit_id the writer reported
  int64_t applied = 0;    // everything up to here is applied
  int64_t stored = 0;     // ... and stored
  uint64_t frames_applied = 0, sessions_ended = 0, engine_errors = 0, stores = 0, rebuilds = 0;
  double engine_cpu_s = 0;  // CPU time inside the engines (AddFrame, SeenCells, EndSession), this thread's clock
  int64_t lag() const { return committed - applied; }
};

class MapFeed {
 public:
  // Takes its own connection; loads every site's engines and their stored
  // state, then catches up from the stored frames on its thread.
  static Result<std::unique_ptr<MapFeed>> Start(std::unique_ptr<storage::Database> db, MapFeedOptions options);
  ~MapFeed();  // Stop(true)
  MapFeed(const MapFeed&) = delete;
  MapFeed& operator=(const MapFeed&) = delete;

  // The writer committed up to `commit_id` (FrameWriter::SetCommitListener).
  void Notify(int64_t commit_id);
  // `done` runs on the feed thread once everything up to `commit_id` is
  // applied and stored (at once when it already is, still on that thread).
  void WhenApplied(int64_t commit_id, std::function<void()> done);
  // Recomputes a site's maps from its stored frames, in commit order, on the
  // feed thread; `done` gets the outcome.
  void Rebuild(int64_t site_id, std::function<void(const Status&)> done);
  // The same, optionally with new engine parameters for the site (stored with
  // the rebuild; validate them first: mapping::ValidateEngineParameters), and
  // progress in [0, 1] on the feed thread.
  struct RebuildRequest {
    int64_t site_id = 0;
    std::optional<std::string> parameters;
    std::function<void(double fraction)> progress;
    std::function<void(const Status&)> done;
  };
  void Rebuild(RebuildRequest request);
  // Called on the feed thread after each item is applied (live, catching
  // up or rebuilding): what the viewer's channel needs to know of it. It
  // must be quick: the feed waits for it.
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

  // The sources of a site's engine as of the last store (what is durable),
  // from any thread; nullopt when the site has no such engine yet.
  std::optional<mapping::MapSnapshot> Sources(int64_t site_id, const std::string& engine) const;

  // Runs `fn` on the feed thread with the site's engine of that name (null
  // when there is none), between items: it sees the map as applied so far.
  // Returns false when the feed did not get to it within `timeout` (busy
  // rebuilding, or stopped); `fn` may then still run later, so it must own
  // what it writes to.
  using EngineQuery = std::function<void(const mapping::MappingEngine* engine)>;
  bool Query(int64_t site_id, const std::string& engine, EngineQuery fn, std::chrono::milliseconds timeout);

  // Ends the thread. flush = false drops what is applied but not stored, as
  // a crash would (for tests of recovery).
  void Stop(bool flush = true);
  MapFeedStats stats() const;

 private:
  struct Site {
    mapping::SiteContext context;
    std::vector<std::unique_ptr<mapping::MappingEngine>> engines;
    std::vector<int64_t> watermarks;          // per engine, as stored or applied
    std::vector<mapping::ChangeSet> dirty;    // per engine, since the last store
    // Per engine: the blocks (mapping::SeenBlock) each session saw since the
    // last store, and those already written (a cache: rows are idempotent).
    std::vector<std::map<int64_t, mapping::ChangeSet>> session_seen;
    std::vector<std::map<int64_t, std::unordered_set<int64_t>>> seen_written;
    struct Snapshot {
      size_t engine;
      int64_t session_id, commit_id;
      std::string sources_json;
    };
    std::vector<Snapshot> snapshots;          // session ends since the last store
    bool touched = false;                     // applied anything since the last store
  };
  MapFeed(std::unique_ptr<storage::Database> db, MapFeedOptions options);
  Result<Site*> SiteFor(int64_t site_id);
  Status LoadSite(int64_t site_id, bool fresh);
  void Apply(const storage::FeedItem& item);
  // One item to every engine of the site (skip_applied: not to those whose
  // watermark is past it); returns the errors.
  uint64_t ApplyToSite(Site& site, const storage::FeedItem& item, bool skip_applied);
  mapping::FrameOrigin OriginOf(const storage::FeedItem& item);
  Status Store();
  void DoRebuild(const RebuildRequest& request);
  void Loop();

  std::unique_ptr<storage::Database> db_;
  storage::Repository repository_;
  const MapFeedOptions options_;
  std::map<int64_t, Site> sites_;  // touched only on the feed thread
  std::map<int64_t, std::shared_ptr<const sensor::SessionShape>> shapes_;  // by session, feed thread

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  MapFeedStats stats_;
  std::vector<std::pair<int64_t, std::function<void()>>> waiters_;
  std::deque<RebuildRequest> rebuilds_;
  struct PendingQuery {
    int64_t site_id;
    std::string engine;
    EngineQuery fn;
    std::shared_ptr<std::promise<void>> done;
  };
  std::deque<PendingQuery> queries_;
  void RunQueries();
  ItemListener item_listener_;
  bool rebuilding_ = false;  // feed thread
  std::map<std::pair<int64_t, std::string>, mapping::MapSnapshot> published_;  // under mutex_
  bool stopping_ = false, flush_on_stop_ = true;
  std::thread thread_;
};

}  // namespace sonomap::ingest
