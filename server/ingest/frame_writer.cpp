#include "server/ingest/frame_writer.h"

#include "common/log.h"

#include <cstdio>

namespace sonomap::ingest {

FrameWriter::FrameWriter(std::unique_ptr<storage::Database> db, FrameWriterOptions options)
    : db_(std::move(db)), repository_(*db_), options_(options), thread_([this] { Loop(); }) {}

FrameWriter::~FrameWriter() { Stop(); }

bool FrameWriter::Submit(storage::FrameRow row, Done done) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_ || queued_frames_ >= options_.max_queue) return false;
    queue_.emplace_back(FrameItem{std::move(row), std::move(done)});
    ++queued_frames_;
  }
  wake_.notify_one();
  return true;
}

bool FrameWriter::Post(Work work) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_) return false;
    queue_.emplace_back(std::move(work));
  }
  wake_.notify_one();
  return true;
}

void FrameWriter::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_ && !thread_.joinable()) return;
    stopping_ = true;
  }
  wake_.notify_one();
  if (thread_.joinable()) thread_.join();
}

std::string FrameWriter::last_failure() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_failure_;
}

FrameWriterStats FrameWriter::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

void FrameWriter::Loop() {
  std::vector<FrameItem> batch;
  std::vector<storage::FrameRow> rows;
  std::vector<Outcome> stored;
  while (true) {
    Work work;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping, and everything is written
      if (std::holds_alternative<Work>(queue_.front())) {
        work = std::move(std::get<Work>(queue_.front()));
        queue_.pop_front();
      } else {
        // The run of frames at the front of the queue, up to max_batch.
        while (!queue_.empty() && batch.size() < options_.max_batch && std::holds_alternative<FrameItem>(queue_.front())) {
          batch.push_back(std::move(std::get<FrameItem>(queue_.front())));
          queue_.pop_front();
        }
        queued_frames_ -= batch.size();
      }
    }
    if (work) {
      work(repository_);
      if (listener_)
        if (auto last = repository_.LastCommitId(); last.ok()) listener_(*last);
      continue;
    }
    rows.clear();
    for (auto& item : batch) rows.push_back(std::move(item.row));
    const auto result = repository_.InsertFrames(rows, &stored);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.batches;
      if (result.ok()) {
        stats_.frames_committed += rows.size();
        stats_.frames_new += static_cast<uint64_t>(*result);
        last_failure_.clear();
      } else {
        stats_.failed += rows.size();
        if (last_failure_.empty())  // once per episode, not per batch
          LogError("store_failed", "storing " + std::to_string(rows.size()) + " frames failed: " + result.message());
        last_failure_ = result.message();
      }
    }
    if (result.ok() && *result > 0 && listener_)
      if (auto last = repository_.LastCommitId(); last.ok()) listener_(*last);
    for (size_t i = 0; i < batch.size(); ++i)
      batch[i].done(result.ok() ? OkStatus() : result.status(), result.ok() ? stored[i] : Outcome::kDuplicate);
    batch.clear();
  }
}

}  // namespace sonomap::ingest
