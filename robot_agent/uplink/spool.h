#pragma once
// The agent's store-and-forward spool: an SQLite file holding the session's
// Hello, the session id the server gave it, and every frame not yet
// acknowledged. A frame is written here before it is sent and deleted once
// the server has acknowledged it, so killing the agent loses nothing: the
// next run with the same spool resumes the session.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/sqlite/sqlite.h"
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
  explicit Spool(std::unique_ptr<sqlite::Connection> db) : db_(std::move(db)) {}
  Result<sqlite::Statement> Prepare(const char* sql);
  Status Run(sqlite::Statement& st);
  std::unique_ptr<sqlite::Connection> db_;
};

}  // namespace sonomap::uplink
