#pragma once
// The one writer thread: it owns the write connection to the database, takes
// frames and other writes from the I/O threads in submission order, commits
// consecutive frames as one transaction (group commit: everything queued
// when a batch starts, up to max_batch) and then calls each frame's callback.
// An acknowledgement sent from that callback is therefore durable.
//
// Callbacks run on the writer thread: they must be quick and must not throw
// (post to the session's strand and return).

#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <variant>

#include "common/status.h"
#include "server/storage/database.h"
#include "server/storage/repository.h"

namespace sonomap::ingest {

struct FrameWriterOptions {
  size_t max_batch = 512;    // frames per transaction
  size_t max_queue = 20000;  // queued frames before Submit refuses (backpressure)
};

struct FrameWriterStats {
  uint64_t batches = 0, frames_committed = 0, frames_new = 0, failed = 0;
};

class FrameWriter {
 public:
  // Called once the frame's transaction has committed (or failed).
  using Outcome = storage::Repository::FrameOutcome;
  using Done = std::function<void(const Status& status, Outcome outcome)>;
  using Work = std::function<void(storage::Repository& repository)>;

  FrameWriter(std::unique_ptr<storage::Database> db, FrameWriterOptions options = {});
  ~FrameWriter();  // Stop()
  FrameWriter(const FrameWriter&) = delete;
  FrameWriter& operator=(const FrameWriter&) = delete;

  // Queues a frame; false (and `done` is not called) when the queue is full
  // or the writer is stopping.
  bool Submit(storage::FrameRow row, Done done);
  // Queues other work (sessions, sites) to run on the writer thread, after
  // everything submitted before it.
  bool Post(Work work);
  // Commits everything queued, then ends the thread. Idempotent.
  void Stop();
  // Called on the writer thread after each transaction that gave out commit
  // ids (frames, session ends) with the highest one: the mapping feed's
  // wake-up. Set before the first Submit; it must be quick.
  void SetCommitListener(std::function<void(int64_t last_commit_id)> listener) { listener_ = std::move(listener); }

  FrameWriterStats stats() const;
  // The error of the last frame transaction if it failed (the storage is in
  // trouble: disk full, I/O error, corruption); empty after one succeeds.
  std::string last_failure() const;

 private:
  struct FrameItem {
    storage::FrameRow row;
    Done done;
  };
  void Loop();

  std::unique_ptr<storage::Database> db_;
  storage::Repository repository_;
  const FrameWriterOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::variant<FrameItem, Work>> queue_;
  size_t queued_frames_ = 0;
  bool stopping_ = false;
  FrameWriterStats stats_;
  std::string last_failure_;
  std::function<void(int64_t)> listener_;
  std::thread thread_;
};

}  // namespace sonomap::ingest
