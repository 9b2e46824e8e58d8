// GET /api/v1/sessions/{id}/frames: an ended session's frames as a frames
// file (wire/frame_file.h, one zstd stream), with its site's prior map in its
// Hello: what `sonomap-agent send` streams to another server, to move a site
// between servers (deploy/shards/README.md), and what `sonomap-agent sources`
// maps offline. An archived session's file is its archive, as written; any
// other is written for the request by the retention's archiver
// (server/storage/session_archive.h: read back and checked before it is
// answered) into a temporary folder, about 0.3 s a thousand frames: through
// a read connection of its own, so that other REST requests do not wait for
// the REST's (and, as every REST request, on a REST worker, not on a thread
// that serves the sockets: server/net/http_session.h).
#include <filesystem>
#include <fstream>
#include <iterator>

#include "common/time.h"
#include "server/api/rest.h"
#include "server/api/rest_util.h"
#include "server/storage/session_archive.h"

namespace sonomap::api {
namespace fs = std::filesystem;

namespace {
// A file's bytes, or why not.
Result<std::string> ReadWhole(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Error("cannot open " + path.string());
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return Status::Error("cannot read " + path.string());
  return bytes;
}
}  // namespace

RestResponse RestApi::SessionFrames(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"site"})) return Error(400, *bad);
  auto found = FindSession(captures.at("id"), query);
  if (!found.record) return found.error;
  const storage::SessionRecord& session = *found.record;
  const std::string what = "session " + std::to_string(session.id);
  if (session.status == "open")
    return Error(409, what + " has not ended: its frames are answered once it has (an EndSession, or the server closing it idle)");
  RestResponse response;
  response.content_type = "application/octet-stream";
  response.content_disposition =
      "attachment; filename=\"" + session.site + "-session-" + std::to_string(session.id) + ".frames.zst\"";
  if (session.archived) {
    std::optional<storage::SessionArchive> archive;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto record = storage::Repository(*db_).GetSessionArchive(session.id);
      if (!record.ok()) return StorageError(what + "'s archive", record.status());
      archive = std::move(record).value();
    }
    const Status there = archive ? storage::CheckSessionArchive(*archive, archive_dir_) : Status::Error("no archive record");
    auto bytes = there.ok() ? ReadWhole(fs::path(archive_dir_) / archive->path) : Result<std::string>(there);
    if (!bytes.ok())
      return Error(410, what + ": its frames were archived and its archive does not read: " + bytes.message());
    response.body = std::move(bytes).value();
    return response;
  }
  std::error_code ec;
  std::string scratch = (fs::temp_directory_path(ec) / "sonomap-frames-XXXXXX").string();
  if (ec || !mkdtemp(scratch.data())) return Error(500, what + ": cannot make a temporary folder for its frames file");
  RestResponse answer;
  // WAL: this connection reads while the writer commits and the REST's own
  // connection answers other requests.
  auto reader = storage::Database::Open(db_->path());
  if (!reader.ok()) {
    fs::remove_all(scratch, ec);
    return StorageError(what + "'s frames", reader.status());
  }
  {
    storage::Repository repository(**reader);
    auto written = storage::WriteSessionArchive(repository, session, scratch, ToUnixNanos(UnixClock::now()));
    auto bytes = written.ok() ? ReadWhole(fs::path(scratch) / written->path) : Result<std::string>(written.status());
    if (bytes.ok()) {
      response.body = std::move(bytes).value();
      answer = std::move(response);
    } else {
      answer = Error(500, what + ": its frames file: " + bytes.message());
    }
  }
  fs::remove_all(scratch, ec);
  return answer;
}

}  // namespace sonomap::api
