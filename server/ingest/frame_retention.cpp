#include "server/ingest/frame_retention.h"

#include <charconv>
#include <cmath>

#include "common/log.h"
#include "common/names.h"
#include "common/time.h"
#include "server/storage/session_archive.h"

namespace sonomap::ingest {

Result<double> ParseRetention(const std::string& text) {
  if (text == "0") return 0.0;
  const auto expected = [&] {
    return Status::Error("expected a duration such as 30d, 12h, 90m or 45s (a whole number and its unit), or 0 for forever, got \"" +
                         text + "\"");
  };
  if (text.size() < 2) return expected();
  double unit = 0;
  switch (text.back()) {
    case 'd': unit = 86400; break;
    case 'h': unit = 3600; break;
    case 'm': unit = 60; break;
    case 's': unit = 1; break;
    default: return expected();
  }
  long long n = 0;
  const char* end = text.data() + text.size() - 1;
  const auto parsed = std::from_chars(text.data(), end, n);
  if (parsed.ec != std::errc() || parsed.ptr != end || n < 1 || n > 100LL * 365 * 86400) return expected();
  return static_cast<double>(n) * unit;
}

Result<std::map<std::string, double>> ParseSiteRetentions(const std::string& text) {
  std::map<std::string, double> out;
  size_t at = 0;
  while (at < text.size()) {
    size_t comma = text.find(',', at);
    if (comma == std::string::npos) comma = text.size();
    const std::string part = text.substr(at, comma - at);
    const size_t eq = part.find('=');
    if (eq == std::string::npos || !IsValidName(part.substr(0, eq)))
      return Status::Error("expected SITE=DURATION[,SITE=DURATION...] with site names of " + std::string(kNameRule) + ", got \"" +
                           part + "\"");
    auto keep = ParseRetention(part.substr(eq + 1));
    if (!keep.ok()) return Status::Error("site " + part.substr(0, eq) + ": " + keep.message());
    out[part.substr(0, eq)] = *keep;
    at = comma + 1;
  }
  return out;
}

Result<std::unique_ptr<FrameRetention>> FrameRetention::Start(const std::string& db_path, FrameRetentionOptions options,
                                                              bool start_thread) {
  auto db = storage::Database::Open(db_path, options.database_options);
  if (!db.ok()) return db.status();
  std::unique_ptr<FrameRetention> retention(new FrameRetention(std::move(db).value(), std::move(options)));
  if (start_thread) retention->thread_ = std::thread([r = retention.get()] { r->Loop(); });
  return retention;
}

FrameRetention::FrameRetention(std::unique_ptr<storage::Database> db, FrameRetentionOptions options)
    : db_(std::move(db)), repository_(*db_), options_(std::move(options)) {}

FrameRetention::~FrameRetention() { Stop(); }

void FrameRetention::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);  // so that Loop's wait cannot miss it
    cancel_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

FrameRetentionStats FrameRetention::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

double FrameRetention::KeepSeconds(const std::string& site) const {
  const auto it = options_.site_keep_s.find(site);
  return it == options_.site_keep_s.end() ? options_.keep_s : it->second;
}

void FrameRetention::Loop() {
  while (true) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait_for(lock, std::chrono::duration<double>(options_.check_every_s), [&] { return cancel_.load(); });
      if (cancel_) return;
    }
    if (Status s = RunOnce(); !s.ok()) LogError("retention_failed", "frames retention: " + s.message());
  }
}

Status FrameRetention::DeleteFrames(int64_t session_id) {
  while (!cancel_) {
    auto deleted = repository_.DeleteArchivedFrames(session_id, options_.delete_batch);
    if (!deleted.ok()) return deleted.status();
    if (*deleted == 0) return OkStatus();
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.frames_deleted += static_cast<uint64_t>(*deleted);
  }
  return OkStatus();
}

Status FrameRetention::Vacuum() {
  auto incremental = repository_.VacuumsIncrementally();
  if (!incremental.ok()) return incremental.status();
  if (!*incremental) return OkStatus();  // the free pages are reused instead
  auto free_pages = repository_.FreePages();
  if (!free_pages.ok()) return free_pages.status();
  int64_t before = *free_pages;
  while (before > 0 && !cancel_) {
    auto left = repository_.IncrementalVacuum(options_.vacuum_pages);
    if (!left.ok()) return left.status();
    if (*left >= before) return OkStatus();  // nothing more given back
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stats_.pages_freed += static_cast<uint64_t>(before - *left);
    }
    before = *left;
  }
  return OkStatus();
}

Status FrameRetention::ArchiveSession(const storage::SiteRecord& site, const storage::SessionRecord& session, int64_t now) {
  auto archive = storage::WriteSessionArchive(repository_, session, options_.archive_dir, now, &cancel_);
  if (!archive.ok() && cancel_) return OkStatus();  // stopping: the next start archives it
  Status recorded = archive.ok() ? repository_.AddSessionArchive(*archive) : archive.status();
  if (!recorded.ok()) {
    // Tried again an hour on (a full disk may have room by then), said each time.
    retry_after_ns_[session.id] = now + 3600'000'000'000LL;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.errors;
    }
    LogWarn("archive_failed", "frames retention: site \"" + site.name + "\", session " + std::to_string(session.id) +
                                  ": not archived, its frames stay (tried again in an hour): " + recorded.message());
    return OkStatus();
  }
  retry_after_ns_.erase(session.id);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.sessions_archived;
    stats_.frames_archived += static_cast<uint64_t>(archive->frame_count);
    stats_.bytes_archived += static_cast<uint64_t>(archive->bytes);
  }
  LogInfo("session_archived", "frames retention: site \"" + site.name + "\", session " + std::to_string(session.id) + ": " +
                                  std::to_string(archive->frame_count) + " frames to " + options_.archive_dir + "/" +
                                  archive->path + " (" + std::to_string(archive->bytes) + " bytes)");
  return DeleteFrames(session.id);
}

Status FrameRetention::RunOnce() {
  std::lock_guard<std::mutex> run(run_mutex_);
  const int64_t now = options_.now_ns ? options_.now_ns() : ToUnixNanos(UnixClock::now());
  // What a stop left: archived sessions with rows still in the table.
  auto unfinished = repository_.ArchivedSessionsWithFrames();
  if (!unfinished.ok()) return unfinished.status();
  for (const int64_t session : *unfinished) SONOMAP_RETURN_IF_ERROR(DeleteFrames(session));
  auto sites = repository_.ListSites();
  if (!sites.ok()) return sites.status();
  uint64_t waiting = 0;
  for (const auto& site : *sites) {
    const double keep_s = KeepSeconds(site.name);
    if (keep_s <= 0) continue;
    const int64_t heard_before = now - static_cast<int64_t>(keep_s * 1e9);
    for (int64_t after_id = 0;;) {  // a hundred sessions a read
      auto due = repository_.SessionsToArchive(site.id, heard_before, after_id, 100);
      if (!due.ok()) return due.status();
      if (due->empty()) break;
      after_id = due->back().id;
      for (const auto& session : *due) {
        if (cancel_) return OkStatus();
        if (const auto r = retry_after_ns_.find(session.id); r != retry_after_ns_.end() && now < r->second) continue;
        if (options_.mapped && !options_.mapped(site.id, *session.closed_at_commit)) {
          ++waiting;  // its engines catch up first; the next pass tries again
          continue;
        }
        SONOMAP_RETURN_IF_ERROR(ArchiveSession(site, session, now));
      }
    }
  }
  SONOMAP_RETURN_IF_ERROR(Vacuum());
  std::lock_guard<std::mutex> lock(mutex_);
  ++stats_.passes;
  stats_.waiting_for_maps = waiting;
  return OkStatus();
}

}  // namespace sonomap::ingest
