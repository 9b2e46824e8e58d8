#pragma once
// Opening, resuming and closing agent sessions: the database side of the
// /ws/agent protocol, run on the writer thread (so it is ordered with the
// frames). Transport-free: the net layer calls in and gets callbacks.

#include <functional>
#include <string>
#include <vector>

#include "common/status.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "server/ingest/frame_writer.h"
#include "server/ingest/map_feed.h"
#include "wire/validation.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

namespace sonomap::ingest {

struct OpenedSession {
  int64_t session_id = 0;
  int64_t last_durable_seq = 0;    // 0: nothing stored yet
  int64_t last_time_unix_ns = 0;   // of that frame (INT64_MIN when none)
  sensor::SessionShape shape;
  bool resumed = false;
  // A resume of a session that is already closed (its SessionClosed was
  // lost): the agent gets SessionClosed again, with this count.
  bool already_closed = false;
  int64_t frame_count = 0;
};

// An error for the agent: the protocol code and a message.
struct SessionError {
  v1::Error::Code code;
  std::string message;
};

class IngestService {
 public:
  // With a feed, a session is reported closed only once its site's engines
  // have applied (and stored) every frame of it.
  explicit IngestService(FrameWriter& writer, MapFeed* feed = nullptr) : writer_(writer), feed_(feed) {}

  using OpenDone = std::function<void(const OpenedSession* opened, const SessionError* error)>;
  // Validates the Hello, finds or creates the site (its map must match) and
  // the robot, then opens a new session or resumes `resume_session_id`.
  // `done` runs on the writer thread.
  void Open(const v1::Hello& hello, OpenDone done);

  using CloseDone = std::function<void(const Status& status, int64_t frame_count)>;
  // Closes the session after everything submitted before this call is
  // committed and, with a feed, applied by the mapping engines. `done` runs
  // on the writer thread or the feed's.
  void Close(int64_t session_id, int64_t ended_at_ns, CloseDone done);

  // The session was active now (its connection ends): the idle time
  // starts again from here.
  void Touch(int64_t session_id);
  // Closes, as abandoned, the open sessions silent for `idle_s` that no
  // connection holds (`live`); `done` gets how many (writer thread).
  void AbandonIdle(double idle_s, std::vector<int64_t> live, std::function<void(size_t)> done = {});

  FrameWriter& writer() { return writer_; }
  // The largest prior map a new site may bring, in cells (each layer read,
  // render and viewer snapshot scales with it).
  static constexpr uint64_t kDefaultMaxMapCells = 4u << 20;  // 2048 x 2048: a 100 m square at 5 cm
  void set_max_map_cells(uint64_t cells) { max_map_cells_ = cells; }

 private:
  FrameWriter& writer_;
  MapFeed* feed_;
  uint64_t max_map_cells_ = kDefaultMaxMapCells;
};

}  // namespace sonomap::ingest
