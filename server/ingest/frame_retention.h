#pragma once
// The frames' retention: a closed session whose last frame is older than
// its site's retention, and which every engine of its site has mapped and
// stored (MapFeed::Stored), is archived to a frames file
// (storage::WriteSessionArchive: written, synced, read back and checked);
// then its rows leave the frames table a few hundred at a time, each batch
// a short transaction of its own, so that the writer's commits (and the
// agents' acks) wait milliseconds, not the length of a session; then the
// freed pages go back to the file system (PRAGMA incremental_vacuum, a few
// MiB a step) on a database made with auto_vacuum=INCREMENTAL, or stay free
// for new frames on an older one. The maps, the session's record, its
// sources and the timeline of the site's sources stay; a rebuild reads the
// archive back (storage::SiteFeed). A stop between the steps loses
// nothing: an archive is recorded before any row goes, and the next pass
// deletes what is left.
//
// Its own thread and connection; a pass every `check_every_s`, and RunOnce
// for tests and tools.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "common/status.h"
#include "server/storage/database.h"
#include "server/storage/repository.h"

namespace sonomap::ingest {

struct FrameRetentionOptions {
  // How long a site keeps a closed session's frames in the database, from
  // when it was last heard from (the server's clock); 0: forever. 30 days:
  // a month of sessions can be rebuilt and replayed from the database, and
  // at 2.8 KB a frame and 10 Hz a robot adds 100 MB an hour, so a robot
  // mapping 8 hours a day holds some 24 GB of frames.
  double keep_s = 30 * 86400.0;
  std::map<std::string, double> site_keep_s;  // by site name, overriding keep_s (0: forever)
  std::string archive_dir;                    // where the archives go (SITE/session-ID.frames)
  double check_every_s = 600;
  int64_t delete_batch = 500;     // frames per transaction: about 5 ms of the writer's time
  int64_t vacuum_pages = 256;     // pages given back per step: 4 MiB at 16 KiB pages
  // Every engine of the site stored every item up to commit_id.
  std::function<bool(int64_t site_id, int64_t commit_id)> mapped;
  std::function<int64_t()> now_ns;  // the clock; unset: the system's
  storage::DatabaseOptions database_options;
};

struct FrameRetentionStats {
  uint64_t passes = 0, sessions_archived = 0, frames_archived = 0, frames_deleted = 0, errors = 0;
  uint64_t bytes_archived = 0;  // the archives' sizes
  uint64_t pages_freed = 0;     // given back to the file system
  uint64_t waiting_for_maps = 0;  // sessions old enough whose site's engines had not stored them (last pass)
};

class FrameRetention {
 public:
  // Opens its connection on `db_path`; with start_thread, a pass every
  // check_every_s until Stop.
  static Result<std::unique_ptr<FrameRetention>> Start(const std::string& db_path, FrameRetentionOptions options,
                                                       bool start_thread = true);
  ~FrameRetention();  // Stop()
  FrameRetention(const FrameRetention&) = delete;
  FrameRetention& operator=(const FrameRetention&) = delete;

  // One pass: the deletions a stop cut short, then every session due, then
  // the vacuum. An error on one session is logged and counted, and the
  // session is tried again an hour later; the others go on.
  Status RunOnce();
  void Stop();
  FrameRetentionStats stats() const;
  // The retention of a site (keep_s or its own).
  double KeepSeconds(const std::string& site) const;

 private:
  FrameRetention(std::unique_ptr<storage::Database> db, FrameRetentionOptions options);
  // Writes, records and deletes one session's frames; a failure is logged
  // and counted, and the session tried again later.
  Status ArchiveSession(const storage::SiteRecord& site, const storage::SessionRecord& session, int64_t now);
  Status DeleteFrames(int64_t session_id);
  Status Vacuum();
  void Loop();

  std::unique_ptr<storage::Database> db_;
  storage::Repository repository_;
  const FrameRetentionOptions options_;
  std::mutex run_mutex_;  // one pass at a time (the thread's and RunOnce's)
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::atomic<bool> cancel_{false};  // Stop: set under mutex_, read anywhere
  FrameRetentionStats stats_;
  std::map<int64_t, int64_t> retry_after_ns_;  // sessions whose archive failed: when to try again
  std::thread thread_;
};

// "30d", "12h", "90m", "45s" or "0" (forever) as seconds; an error names the text.
Result<double> ParseRetention(const std::string& text);
// "SITE=DURATION,SITE=DURATION" as a map; an error names the part.
Result<std::map<std::string, double>> ParseSiteRetentions(const std::string& text);

}  // namespace sonomap::ingest
