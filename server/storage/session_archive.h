#pragma once
// A session's archive: its frames written out of the database into a
// frames file (wire/frame_file.h, which `sonomap-agent sources` and
// `frames` read), checked by reading it back before any row goes; and the
// site's feed with the archived frames put back in their places, for a lane
// that replays the site's history (a rebuild, or an engine new to the
// site). The policy that decides when: server/ingest/frame_retention.h.

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "server/storage/repository.h"

namespace sonomap::wire {
class FrameFileReader;
}

namespace sonomap::storage {

// The archive directory of a database when none is given: its path with
// ".archive" appended, beside it.
std::string DefaultArchiveDir(const std::string& db_path);

// "SITE/session-ID.frames.zst": where a session's archive goes, relative to the
// archive directory (a site's name is a safe path step, common/names.h).
std::string ArchivePath(const std::string& site, int64_t session_id);

// Writes the session's Hello (with its site's prior map, which the stored
// Hello leaves to the site), its frames in seq order and an EndSession to
// archive_dir/ArchivePath (under a partial name, synced, renamed into
// place, the folder synced), then reads the file back as the server takes
// a session (wire::FrameFileSession) and checks that it holds the same
// frames. Returns the record to keep (Repository::AddSessionArchive);
// nothing is recorded or deleted here. An error leaves no file behind, and
// so does `cancel` set (checked every thousand frames: a stop need not
// wait for a long session's archive).
Result<SessionArchive> WriteSessionArchive(Repository& repository, const SessionRecord& session,
                                           const std::string& archive_dir, int64_t now_ns,
                                           const std::atomic<bool>* cancel = nullptr);

// The archive's file is there, of its recorded size and SHA-256: what a
// rebuild checks of every archive before it deletes the maps it would make
// again, and every reader before it reads one.
Status CheckSessionArchive(const SessionArchive& archive, const std::string& archive_dir);

// A session's archived frames in seq order, as the table held them (each
// with its commit_id; received_at_ns 0: the file does not keep it). Checks
// the file first (CheckSessionArchive), and that it holds as many frames as
// the record's commit_ids.
class ArchivedFrames {
 public:
  static Result<std::unique_ptr<ArchivedFrames>> Open(const SessionArchive& archive, const std::string& archive_dir);
  ~ArchivedFrames();
  // The next frame: true with it, false after the last.
  Result<bool> Next(FrameRow& row);

 private:
  ArchivedFrames() = default;
  std::unique_ptr<wire::FrameFileReader> reader_;
  int64_t session_id_ = 0;
  std::vector<int64_t> commits_;
  size_t next_ = 0;
};

// A site's items in commit order (Repository::FeedAfter) with the frames of
// its archived sessions read back from their files, each at its commit_id.
// Such a frame has no received_at_ns (the file does not keep it): 0. Calls
// go forward (`after` at least the last item returned); one that goes back
// starts over. Keeps the archives it is inside open between calls.
class SiteFeed {
 public:
  SiteFeed(Repository& repository, std::string archive_dir, int64_t site_id);
  ~SiteFeed();
  SiteFeed(const SiteFeed&) = delete;
  SiteFeed& operator=(const SiteFeed&) = delete;
  Result<std::vector<FeedItem>> After(int64_t after, int64_t limit);

 private:
  struct OpenArchive {
    std::string robot;
    std::unique_ptr<ArchivedFrames> frames;
    FrameRow peek;  // the next frame (peek.commit_id 0: none)
  };
  Status Open(const SessionArchive& archive, int64_t after);
  Repository& repository_;
  const std::string archive_dir_;
  const int64_t site_id_;
  int64_t last_after_ = 0;
  std::map<int64_t, std::unique_ptr<OpenArchive>> open_;  // by session id
};

}  // namespace sonomap::storage
