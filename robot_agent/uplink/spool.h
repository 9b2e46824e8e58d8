#pragma once
// The agent's store-and-forward spool: an SQLite file holding the session's
// Hello, the session id the server gave it, and every frame not yet
// acknowledged. A frame is written here before it is sent and deleted once
// the server has acknowledged it, so killing the agent loses nothing: the
// next run with the same spool resumes the session.

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"

namespace sonomap::uplink {

class Spool {
 public:
  static Result<std::unique_ptr<Spool>> Open(const std::string& path);
  ~Spool();
  Spool(const Spool&) = delete;
  Spool& operator=(const Spool&) = delete;

  // key/value state: "hello" (serialized Hello), "session_id", "last_seq".
  // A spool that is corrupt or not Sonomap's is an error naming the file.
  Status Set(const std::string& key, const std::string& value);
  Result<std::optional<std::string>> Get(const std::string& key);
  // A number kept as text (0 when absent).
  Result<uint64_t> GetNumber(const std::string& key);

  Status Append(uint64_t seq, const std::string& frame);  // idempotent per seq
  Status AckUpTo(uint64_t seq);                            // deletes seq <= this
  // Up to `limit` frames with seq > after, in seq order.
  Result<std::vector<std::pair<uint64_t, std::string>>> After(uint64_t after, size_t limit);
  Result<uint64_t> LastSeq();      // highest seq ever appended (0 = none)
  Status Clear();                  // a finished session: forget it

 private:
  Spool(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  Status Exec(const std::string& sql);
  sqlite3* db_;
  std::string path_;
};

}  // namespace sonomap::uplink
