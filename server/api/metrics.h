#pragma once
// The server's counters and the ingest-latency histogram, exposed in the
// Prometheus text format on /metrics. Updated from any thread (atomics).

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>

namespace sonomap::api {

class Metrics {
 public:
  std::atomic<uint64_t> frames_received{0}, frames_stored{0}, frames_duplicated{0}, frames_rejected{0};
  std::atomic<uint64_t> sessions_opened{0}, sessions_closed{0}, sessions_abandoned{0};
  std::atomic<int64_t> connections{0};
  std::atomic<uint64_t> http_requests{0}, bad_messages{0}, auth_failures{0};
  // Hellos refused, by the protocol's error code (agent.proto Error.Code).
  std::array<std::atomic<uint64_t>, 9> sessions_refused{};
  std::atomic<uint64_t> slow_agents_dropped{0};
  // Connections closed at accept (over a cap), accept pauses (out of
  // descriptors), agents closed for sending no Hello in time or for taking
  // too long over one message.
  std::atomic<uint64_t> connections_refused{0}, accept_pauses{0}, hello_timeouts{0}, message_timeouts{0},
      tls_handshake_failures{0}, message_memory_refusals{0};
  // The viewer channel: open viewers, messages written, times pending layer
  // deltas were merged into one (a viewer behind), viewers closed as too slow,
  // sign-ins.
  std::atomic<int64_t> viewers{0};
  std::atomic<uint64_t> viewer_messages_sent{0}, viewer_patches_coalesced{0}, slow_viewers_closed{0}, logins{0};
  // More lines in the text format from other parts of the server (the
  // mapping feed's); set before serving.
  std::function<std::string()> extra;

  // Receive-to-commit latency of one frame, seconds.
  void ObserveIngestLatency(double seconds);
  std::string Prometheus() const;

 private:
  static constexpr std::array<double, 12> kBuckets = {0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5};
  std::array<std::atomic<uint64_t>, kBuckets.size() + 1> latency_counts_{};  // last: +Inf
  std::atomic<uint64_t> latency_sum_us_{0};
};

}  // namespace sonomap::api
