#include "robot_agent/uplink/spool.h"

#include <charconv>

namespace sonomap::uplink {
namespace {

// A statement that failed to prepare means the file is not a usable spool
// (corrupt, or another application's): say so with SQLite's reason.
Status NotUsable(const std::string& path, const Status& s) {
  return Status::Error(path + ": not a usable spool: " + s.message().substr(s.message().rfind(": ") + 2));
}

}  // namespace

Result<std::unique_ptr<Spool>> Spool::Open(const std::string& path) {
  // synchronous=NORMAL in WAL: a frame survives the agent crashing (the OS
  // keeps the WAL); FULL would also survive power loss, at a price per frame.
  auto db = sqlite::Connection::Open(path);
  if (!db.ok()) return db.status();
  std::unique_ptr<Spool> spool(new Spool(std::move(db).value()));
  SONOMAP_RETURN_IF_ERROR(spool->db_->Exec(
      "CREATE TABLE IF NOT EXISTS state (key TEXT PRIMARY KEY, value BLOB NOT NULL);"
      "CREATE TABLE IF NOT EXISTS frames (seq INTEGER PRIMARY KEY, frame BLOB NOT NULL);"));
  return spool;
}

Spool::~Spool() = default;

Result<sqlite::Statement> Spool::Prepare(const char* sql) {
  auto st = db_->Prepare(sql);
  if (!st.ok()) return NotUsable(db_->path(), st.status());
  return st;
}

Status Spool::Run(sqlite::Statement& st) {
  auto done = st.Step();
  if (!done.ok()) return Status::Error(db_->path() + ": " + done.message());
  return OkStatus();
}

Status Spool::Set(const std::string& key, const std::string& value) {
  auto st = Prepare("INSERT OR REPLACE INTO state (key, value) VALUES (?, ?)");
  if (!st.ok()) return st.status();
  st->Bind(1, key).BindBlob(2, value);
  return Run(*st);
}

Result<std::optional<std::string>> Spool::Get(const std::string& key) {
  auto st = Prepare("SELECT value FROM state WHERE key = ?");
  if (!st.ok()) return st.status();
  st->Bind(1, key);
  auto row = st->Step();
  if (!row.ok()) return Status::Error(db_->path() + ": " + row.message());
  if (!*row) return std::optional<std::string>();
  return std::optional<std::string>(st->Blob(0));
}

Result<uint64_t> Spool::GetNumber(const std::string& key) {
  auto v = Get(key);
  if (!v.ok()) return v.status();
  if (!*v) return uint64_t{0};
  uint64_t n = 0;
  const std::string& text = **v;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), n);
  if (ec != std::errc() || end != text.data() + text.size())
    return Status::Error(db_->path() + ": corrupt spool: " + key + " is \"" + text.substr(0, 40) + "\", not a number");
  return n;
}

Status Spool::Append(uint64_t seq, const std::string& frame) {
  auto st = Prepare("INSERT OR IGNORE INTO frames (seq, frame) VALUES (?, ?)");
  if (!st.ok()) return st.status();
  st->Bind(1, static_cast<int64_t>(seq)).BindBlob(2, frame);
  SONOMAP_RETURN_IF_ERROR(Run(*st));
  // The highest seq ever spooled, kept apart from the frames (which are deleted when acked).
  auto last = Prepare("INSERT INTO state (key, value) VALUES ('last_seq', ?) ON CONFLICT(key) DO UPDATE SET "
                      "value = MAX(CAST(value AS INTEGER), excluded.value)");
  if (!last.ok()) return last.status();
  last->Bind(1, static_cast<int64_t>(seq));
  return Run(*last);
}

Status Spool::AckUpTo(uint64_t seq) {
  auto st = Prepare("DELETE FROM frames WHERE seq <= ?");
  if (!st.ok()) return st.status();
  st->Bind(1, static_cast<int64_t>(seq));
  return Run(*st);
}

Result<std::vector<std::pair<uint64_t, std::string>>> Spool::After(uint64_t after, size_t limit) {
  auto st = Prepare("SELECT seq, frame FROM frames WHERE seq > ? ORDER BY seq LIMIT ?");
  if (!st.ok()) return st.status();
  st->Bind(1, static_cast<int64_t>(after)).Bind(2, static_cast<int64_t>(limit));
  std::vector<std::pair<uint64_t, std::string>> out;
  while (true) {
    auto row = st->Step();
    if (!row.ok()) return Status::Error(db_->path() + ": " + row.message());
    if (!*row) return out;
    out.emplace_back(static_cast<uint64_t>(st->Int(0)), st->Blob(1));
  }
}

Result<uint64_t> Spool::LastSeq() { return GetNumber("last_seq"); }

Status Spool::Clear() { return db_->Exec("DELETE FROM frames; DELETE FROM state;"); }

}  // namespace sonomap::uplink
