#include "server/storage/session_archive.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <limits>

#include "common/sha256.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "wire/frame_file.h"

namespace sonomap::storage {
namespace fs = std::filesystem;

std::string DefaultArchiveDir(const std::string& db_path) { return db_path + ".archive"; }

std::string ArchivePath(const std::string& site, int64_t session_id) {
  return site + "/session-" + std::to_string(session_id) + ".frames.zst";
}

namespace {

// The file's SHA-256 and size, read in blocks.
Result<std::pair<std::string, int64_t>> FileDigest(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Error(path + ": cannot open");
  Sha256 sha;
  std::string block(1 << 20, '\0');
  int64_t size = 0;
  while (in) {
    in.read(block.data(), static_cast<std::streamsize>(block.size()));
    const auto got = in.gcount();
    sha.Update(std::string_view(block.data(), static_cast<size_t>(got)));
    size += got;
  }
  if (in.bad()) return Status::Error(path + ": read failed");
  return std::pair{sha.FinalHex(), size};
}

}  // namespace

Result<SessionArchive> WriteSessionArchive(Repository& repository, const SessionRecord& session,
                                           const std::string& archive_dir, int64_t now_ns, const std::atomic<bool>* cancel) {
  const std::string what = "session " + std::to_string(session.id);
  SessionArchive archive;
  archive.session_id = session.id;
  archive.site_id = session.site_id;
  archive.path = ArchivePath(session.site, session.id);
  const fs::path full = fs::path(archive_dir) / archive.path;
  std::error_code ec;
  fs::create_directories(full.parent_path(), ec);
  if (ec) return Status::Error(what + ": cannot make the folder " + full.parent_path().string() + ": " + ec.message());

  auto hello_bytes = repository.SessionHello(session.id);
  if (!hello_bytes.ok()) return hello_bytes.status();
  v1::AgentMessage message;
  if (!message.mutable_hello()->ParseFromString(*hello_bytes)) return Status::Error(what + ": its stored Hello does not parse");
  // The site's map back in the Hello (a session's is kept once, with its
  // site), so that the archive maps on its own (`sonomap-agent sources`).
  auto map = repository.SiteMap(session.site_id);
  if (!map.ok()) return map.status();
  if (!message.mutable_hello()->mutable_prior_map()->ParseFromString(*map))
    return Status::Error(what + ": its site's stored map does not parse");
  // A file there already is what an archive cut short left (written, not
  // recorded: nothing reads it), and is replaced, when it is this session's;
  // one of another session is refused (two servers' --archive-dir shared).
  if (fs::exists(full, ec)) {
    v1::AgentMessage first;
    auto existing = wire::FrameFileReader::Open(full.string());
    auto read = existing.ok() ? (*existing)->Next(first) : Result<bool>(existing.status());
    const v1::Hello& ours = message.hello();
    if (!read.ok() || !*read || !first.has_hello() || first.hello().robot_id() != ours.robot_id() ||
        first.hello().site() != ours.site() || first.hello().started_at_unix_ns() != ours.started_at_unix_ns())
      return Status::Error(what + ": " + full.string() +
                           " exists and is not this session's archive (is --archive-dir shared with another server?); "
                           "refusing to replace it");
  }
  auto writer = wire::FrameFileWriter::Create(full.string());
  if (!writer.ok()) return writer.status();
  SONOMAP_RETURN_IF_ERROR((*writer)->Write(message));
  // What went in, to compare with what reads back: each frame as it parses.
  Sha256 written;
  std::vector<int64_t> commits;
  int64_t after = 0;
  while (true) {
    if (cancel && *cancel) return Status::Error(what + ": cancelled (the server is stopping)");
    auto rows = repository.Frames(session.id, after, 1000);
    if (!rows.ok()) return rows.status();
    if (rows->empty()) break;
    for (const FrameRow& row : *rows) {
      if (!message.mutable_frame()->ParseFromString(row.payload))
        return Status::Error(what + ": its stored frame " + std::to_string(row.seq) + " does not parse");
      if (!commits.empty() && row.commit_id <= commits.back())
        return Status::Error(what + ": frame " + std::to_string(row.seq) + "'s commit_id does not follow the frame before it");
      commits.push_back(row.commit_id);
      written.Update(message.frame().SerializeAsString());
      SONOMAP_RETURN_IF_ERROR((*writer)->Write(message));
      after = row.seq;
    }
  }
  if (commits.empty()) return Status::Error(what + ": no frames to archive");
  message.mutable_end_session()->set_last_seq(static_cast<uint64_t>(after));
  SONOMAP_RETURN_IF_ERROR((*writer)->Write(message));
  SONOMAP_RETURN_IF_ERROR((*writer)->Close(/*durable=*/true));

  // Read back as any reader takes it; a mismatch removes the file.
  const auto refuse = [&](const Status& s) {
    fs::remove(full, ec);
    return Status::Error(what + ": its archive " + full.string() + " does not read back: " + s.message());
  };
  auto reading = wire::FrameFileSession::Open(full.string());
  if (!reading.ok()) return refuse(reading.status());
  Sha256 read;
  int64_t frames = 0;
  v1::Frame frame;
  while (true) {
    auto more = (*reading)->Next(frame);
    if (!more.ok()) return refuse(more.status());
    if (!*more) break;
    read.Update(frame.SerializeAsString());
    ++frames;
  }
  if (frames != static_cast<int64_t>(commits.size()) || read.FinalHex() != written.FinalHex())
    return refuse(Status::Error(std::to_string(frames) + " frames read of " + std::to_string(commits.size()) + " written, or not the same"));
  auto digest = FileDigest(full.string());
  if (!digest.ok()) return refuse(digest.status());
  archive.frame_count = frames;
  archive.last_seq = after;
  archive.first_commit = commits.front();
  archive.last_commit = commits.back();
  archive.commit_ids = EncodeCommitIds(commits);
  archive.sha256 = digest->first;
  archive.bytes = digest->second;
  archive.archived_at_ns = now_ns;
  return archive;
}

Status CheckSessionArchive(const SessionArchive& archive, const std::string& archive_dir) {
  const fs::path full = fs::path(archive_dir) / archive.path;
  std::error_code ec;
  const auto size = fs::file_size(full, ec);
  if (ec) return Status::Error("session " + std::to_string(archive.session_id) + "'s archive " + full.string() + ": " + ec.message());
  if (static_cast<int64_t>(size) != archive.bytes)
    return Status::Error("session " + std::to_string(archive.session_id) + "'s archive " + full.string() + " holds " +
                         std::to_string(size) + " bytes, not the " + std::to_string(archive.bytes) + " it was written with");
  // The bytes too (a read of the compressed file, a few ms a session): a
  // damaged archive is named here, before a rebuild deletes the maps it
  // would recompute from it, not halfway through.
  auto digest = FileDigest(full.string());
  if (!digest.ok()) return Status::Error("session " + std::to_string(archive.session_id) + "'s archive: " + digest.message());
  if (digest->first != archive.sha256)
    return Status::Error("session " + std::to_string(archive.session_id) + "'s archive " + full.string() +
                         " holds other bytes than it was written with (SHA-256 " + digest->first.substr(0, 16) +
                         "..., recorded " + archive.sha256.substr(0, 16) + "...)");
  return OkStatus();
}

Result<std::unique_ptr<ArchivedFrames>> ArchivedFrames::Open(const SessionArchive& archive, const std::string& archive_dir) {
  SONOMAP_RETURN_IF_ERROR(CheckSessionArchive(archive, archive_dir));
  std::unique_ptr<ArchivedFrames> frames(new ArchivedFrames());
  frames->session_id_ = archive.session_id;
  auto commits = DecodeCommitIds(archive.commit_ids, archive.frame_count);
  if (!commits.ok()) return Status::Error("session " + std::to_string(archive.session_id) + ": " + commits.message());
  frames->commits_ = std::move(commits).value();
  auto reader = wire::FrameFileReader::Open((fs::path(archive_dir) / archive.path).string());
  if (!reader.ok()) return reader.status();
  frames->reader_ = std::move(reader).value();
  return frames;
}

ArchivedFrames::~ArchivedFrames() = default;

Result<bool> ArchivedFrames::Next(FrameRow& row) {
  v1::AgentMessage message;
  while (true) {
    auto more = reader_->Next(message);
    if (!more.ok()) return more.status();
    if (!*more || message.has_end_session()) {
      if (next_ != commits_.size())
        return Status::Error(reader_->path() + ": " + std::to_string(next_) + " frames, where its record keeps " +
                             std::to_string(commits_.size()) + " commit_ids");
      return false;
    }
    if (!message.has_frame()) continue;  // the Hello
    if (next_ >= commits_.size())
      return Status::Error(reader_->path() + ": more frames than the " + std::to_string(commits_.size()) + " its record keeps");
    const v1::Frame& frame = message.frame();
    row = {session_id_, static_cast<int64_t>(frame.seq()), frame.time_unix_ns(), 0, frame.SerializeAsString(), commits_[next_++]};
    return true;
  }
}

SiteFeed::SiteFeed(Repository& repository, std::string archive_dir, int64_t site_id)
    : repository_(repository), archive_dir_(std::move(archive_dir)), site_id_(site_id) {}

SiteFeed::~SiteFeed() = default;

Status SiteFeed::Open(const SessionArchive& listed, int64_t after) {
  auto record = repository_.GetSessionArchive(listed.session_id);
  if (!record.ok()) return record.status();
  if (!*record) return Status::Error("session " + std::to_string(listed.session_id) + ": its archive record went");
  auto open = std::make_unique<OpenArchive>();
  auto session = repository_.GetSession(listed.session_id);
  if (!session.ok()) return session.status();
  if (*session) open->robot = (*session)->robot;
  auto frames = ArchivedFrames::Open(**record, archive_dir_);
  if (!frames.ok()) return frames.status();
  open->frames = std::move(frames).value();
  // To the first frame past `after`.
  do {
    auto more = open->frames->Next(open->peek);
    if (!more.ok()) return more.status();
    if (!*more) open->peek.commit_id = 0;
  } while (open->peek.commit_id != 0 && open->peek.commit_id <= after);
  open_[listed.session_id] = std::move(open);
  return OkStatus();
}

Result<std::vector<FeedItem>> SiteFeed::After(int64_t after, int64_t limit) {
  if (after < last_after_) open_.clear();  // a replay from the start again
  last_after_ = after;
  // The table's rows and the archives in one state of the file: a session
  // archived between the two reads would otherwise come from both.
  SONOMAP_RETURN_IF_ERROR(repository_.BeginRead());
  auto stored = repository_.FeedAfter(after, limit, site_id_);
  auto archives = stored.ok() ? repository_.SiteArchives(site_id_, after, /*with_commit_ids=*/false)
                              : Result<std::vector<SessionArchive>>(stored.status());
  repository_.Rollback();  // nothing written: ends the read
  if (!stored.ok()) return stored.status();
  if (!archives.ok()) return archives.status();
  if (archives->empty()) {
    open_.clear();
    return stored;
  }
  const bool full = static_cast<int64_t>(stored->size()) >= limit;
  std::vector<FeedItem> out;
  size_t from_db = 0, next_archive = 0;
  while (static_cast<int64_t>(out.size()) < limit) {
    const int64_t db_next = from_db < stored->size() ? (*stored)[from_db].commit_id : std::numeric_limits<int64_t>::max();
    // Past the last stored item of a full read, the table may hold more:
    // the next call reads them.
    if (full && from_db >= stored->size()) break;
    OpenArchive* best = nullptr;
    for (auto& [id, open] : open_)
      if (open->peek.commit_id != 0 && (!best || open->peek.commit_id < best->peek.commit_id)) best = open.get();
    const int64_t candidate = std::min(db_next, best ? best->peek.commit_id : std::numeric_limits<int64_t>::max());
    // An archive that begins before the next item may hold it.
    if (next_archive < archives->size() && (*archives)[next_archive].first_commit <= candidate) {
      if (!open_.count((*archives)[next_archive].session_id)) SONOMAP_RETURN_IF_ERROR(Open((*archives)[next_archive], after));
      ++next_archive;
      continue;
    }
    if (candidate == std::numeric_limits<int64_t>::max()) break;
    if (best && best->peek.commit_id == candidate && candidate < db_next) {
      FeedItem item;
      item.commit_id = candidate;
      item.site_id = site_id_;
      item.session_id = best->peek.session_id;
      item.robot = best->robot;
      item.seq = best->peek.seq;
      item.payload = std::move(best->peek.payload);
      out.push_back(std::move(item));
      auto more = best->frames->Next(best->peek);
      if (!more.ok()) return more.status();
      if (!*more) open_.erase(out.back().session_id);
    } else {
      out.push_back(std::move((*stored)[from_db++]));
    }
  }
  return out;
}

}  // namespace sonomap::storage
