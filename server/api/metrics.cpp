#include "server/api/metrics.h"

#include <tuple>

#include <cstdio>

namespace sonomap::api {

void Metrics::ObserveIngestLatency(double seconds) {
  size_t i = 0;
  while (i < kBuckets.size() && seconds > kBuckets[i]) ++i;
  latency_counts_[i].fetch_add(1, std::memory_order_relaxed);
  latency_sum_us_.fetch_add(static_cast<uint64_t>(seconds * 1e6), std::memory_order_relaxed);
}

std::string Metrics::Prometheus() const {
  std::string out;
  char line[256];
  const auto counter = [&](const char* name, const char* help, uint64_t v) {
    std::snprintf(line, sizeof line, "# HELP %s %s\n# TYPE %s counter\n%s %llu\n", name, help, name, name,
                  static_cast<unsigned long long>(v));
    out += line;
  };
  counter("sonomap_frames_received_total", "Frames received from agents.", frames_received);
  counter("sonomap_frames_stored_total", "Frames committed to the database (first time seen).", frames_stored);
  counter("sonomap_frames_duplicated_total", "Frames received again and not stored twice.", frames_duplicated);
  counter("sonomap_frames_rejected_total", "Frames refused by validation.", frames_rejected);
  counter("sonomap_sessions_opened_total", "Agent sessions opened or resumed.", sessions_opened);
  counter("sonomap_sessions_closed_total", "Agent sessions closed by EndSession.", sessions_closed);
  counter("sonomap_http_requests_total", "HTTP requests served.", http_requests);
  counter("sonomap_bad_messages_total", "Malformed or unexpected messages.", bad_messages);
  counter("sonomap_auth_failures_total", "Refused tokens.", auth_failures);
  counter("sonomap_slow_agents_dropped_total", "Agents dropped because their write queue was full.", slow_agents_dropped);
  counter("sonomap_connections_refused_total", "Connections closed at accept: over the total or per-address cap.",
          connections_refused);
  counter("sonomap_sessions_abandoned_total", "Sessions closed by the server after the idle timeout.", sessions_abandoned);
  counter("sonomap_accept_pauses_total", "Accepts paused for lack of file descriptors.", accept_pauses);
  counter("sonomap_hello_timeouts_total", "Agent connections closed for sending no Hello in time.", hello_timeouts);
  counter("sonomap_message_timeouts_total", "Agent connections closed for taking over --message-timeout to send one message.",
          message_timeouts);
  counter("sonomap_tls_handshake_failures_total", "Connections that did not complete a TLS handshake (with --tls-cert).",
          tls_handshake_failures);
  counter("sonomap_message_memory_refusals_total",
          "Agent messages refused because the messages being received at once passed --message-memory.",
          message_memory_refusals);
  counter("sonomap_viewer_messages_sent_total", "Messages written to viewers on /ws/viewer.", viewer_messages_sent);
  counter("sonomap_viewer_deltas_coalesced_total", "Times a viewer's pending layer deltas were merged into one.",
          viewer_patches_coalesced);
  counter("sonomap_slow_viewers_closed_total", "Viewers closed for falling too far behind.", slow_viewers_closed);
  counter("sonomap_logins_total", "Viewer sign-ins (POST /api/v1/login) accepted.", logins);
  // agent.proto's Error.Code, in order.
  static constexpr std::array<const char*, 9> kReasons = {"unspecified",     "bad_message", "unauthenticated",
                                                          "invalid_frame",   "map_mismatch", "unknown_session",
                                                          "overloaded",      "internal",     "superseded"};
  static_assert(kReasons.size() == std::tuple_size_v<decltype(sessions_refused)>);
  out += "# HELP sonomap_sessions_refused_total Hellos refused, by reason.\n# TYPE sonomap_sessions_refused_total counter\n";
  for (size_t i = 0; i < sessions_refused.size(); ++i) {
    std::snprintf(line, sizeof line, "sonomap_sessions_refused_total{reason=\"%s\"} %llu\n", kReasons[i],
                  static_cast<unsigned long long>(sessions_refused[i].load()));
    out += line;
  }
  std::snprintf(line, sizeof line, "# HELP sonomap_connections Open connections.\n# TYPE sonomap_connections gauge\nsonomap_connections %lld\n",
                static_cast<long long>(connections.load()));
  out += line;
  std::snprintf(line, sizeof line, "# HELP sonomap_viewers Open viewer channels.\n# TYPE sonomap_viewers gauge\nsonomap_viewers %lld\n",
                static_cast<long long>(viewers.load()));
  out += line;
  out += "# HELP sonomap_ingest_latency_seconds Frame receive-to-commit latency.\n# TYPE sonomap_ingest_latency_seconds histogram\n";
  uint64_t cumulative = 0;
  for (size_t i = 0; i < kBuckets.size(); ++i) {
    cumulative += latency_counts_[i].load();
    std::snprintf(line, sizeof line, "sonomap_ingest_latency_seconds_bucket{le=\"%g\"} %llu\n", kBuckets[i],
                  static_cast<unsigned long long>(cumulative));
    out += line;
  }
  cumulative += latency_counts_.back().load();
  std::snprintf(line, sizeof line,
                "sonomap_ingest_latency_seconds_bucket{le=\"+Inf\"} %llu\nsonomap_ingest_latency_seconds_sum %.6f\n"
                "sonomap_ingest_latency_seconds_count %llu\n",
                static_cast<unsigned long long>(cumulative), static_cast<double>(latency_sum_us_.load()) * 1e-6,
                static_cast<unsigned long long>(cumulative));
  out += line;
  if (extra) out += extra();
  return out;
}

}  // namespace sonomap::api
