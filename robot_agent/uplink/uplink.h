#pragma once
// The agent's connection to sonomap-server (/ws/agent): store-and-forward
// with a window. Every frame is spooled (spool.h) before it is sent and
// leaves the spool when acknowledged; up to `window` frames are in flight. A
// lost connection is retried with exponential backoff and full jitter and the
// session resumed from the server's last durable seq; an agent restarted
// with the same spool resumes its session too (frames it produces again with
// a seq already spooled are skipped: the simulator and a replay produce the
// same frames for the same seq).
//
// Threads: Send() and Finish() may be called from one producer thread; the
// network runs on the uplink's own thread, which alone touches the spool.

#include <atomic>
#include <future>
#include <memory>
#include <optional>
#include <string>
#include <vector>
#include <thread>

#include "common/status.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "robot_agent/seams/frame_sink.h"
#include "robot_agent/uplink/spool.h"

namespace sonomap::uplink {

struct UplinkOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 8080;
  bool tls = false;        // wss://: TLS, the server's certificate verified for `host`
  std::string ca_path;     // with tls: the PEM CA bundle to verify against; empty = the system's
  std::string spool_path;  // required
  int window = 256;        // frames in flight until the server's Welcome says otherwise
  double max_backoff_s = 5.0;
  // When > 0: after this long without reaching the server (no Welcome), the
  // uplink fails (the agent exits 1); the frames stay in the spool for the
  // next run. 0: retry for ever.
  double give_up_after_s = 0;
};

// Parses "ws://HOST:PORT" or "wss://HOST:PORT" (the path, if any, must be
// /ws/agent).
Result<UplinkOptions> ParseServerUrl(const std::string& url);

struct UplinkStats {
  uint64_t sent = 0, acked = 0, retransmitted = 0, reconnects = 0, skipped = 0;
  uint64_t session_id = 0, frame_count = 0;  // from SessionClosed
  // Per acknowledged frame: the system clock at its acknowledgement less the
  // time of its last audio sample, seconds. The latency from capture to the
  // server when the sensors are timed by the system clock (live, ros); for a
  // recording or a simulation it says only how old its times are.
  std::vector<double> capture_to_ack_s;
};

class Uplink {
 public:
  // Opens the spool (resuming the session it holds, if any: it must be for
  // the same site and robot) and starts connecting.
  static Result<std::unique_ptr<Uplink>> Start(const UplinkOptions& options, const v1::Hello& hello);
  ~Uplink();

  // Queues a frame (spooled on the uplink thread, then sent).
  void Send(v1::Frame frame);
  // The error that ended the uplink early (it sends nothing more), if any.
  std::optional<std::string> failure() const;
  // Sends EndSession once every frame up to `last_seq` is acknowledged and
  // waits for the server's SessionClosed. A fatal error (refused token, bad
  // frame, map mismatch) ends it early with that error.
  Result<UplinkStats> Finish(uint64_t last_seq);

 private:
  class Impl;
  explicit Uplink(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The uplink as a frame sink: Write fails once the uplink has (so a run
// stops early); Finish waits for SessionClosed; stats() then holds the summary.
class UplinkSink : public seams::FrameSink {
 public:
  explicit UplinkSink(std::unique_ptr<Uplink> uplink) : uplink_(std::move(uplink)) {}
  Status Write(const sensor::Frame& frame) override;
  Status Finish(uint64_t last_seq) override;
  const UplinkStats& stats() const { return stats_; }

 private:
  std::unique_ptr<Uplink> uplink_;
  UplinkStats stats_;
};

}  // namespace sonomap::uplink
