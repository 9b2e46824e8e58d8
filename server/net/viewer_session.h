#pragma once
// One browser on /ws/viewer (proto/sonomap/v1/viewer.proto): it sends
// Subscribe requests, the ViewerHub answers through this session's queue.
//
// The queue is where a slow viewer falls behind gracefully. Events
// (snapshots, session starts and ends, status) are kept in order; layer
// patches are merged into one while they wait (a cell's latest value wins,
// so what waits is at most one grid); sources and robots keep only their
// latest message. A viewer whose events overflow `viewer_queue_messages` or
// whose queue holds more than `viewer_queue_bytes`, or whose write has not
// finished within `viewer_slow_timeout_s`, is told (a ServerStatus, then
// the close frame's reason) and closed. Nothing here waits on the hub or
// on ingest: every call from the hub is posted to this connection's strand.

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <chrono>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "common/beast/web_socket.h"
#include "server/net/shared_state.h"
#include "server/live/viewer_hub.h"
#include "server/net/aliases.h"

namespace sonomap::net {

class ViewerSession : public live::ViewerSink, public std::enable_shared_from_this<ViewerSession> {
 public:
  ViewerSession(MaybeTlsStream stream, SharedState& shared, std::unique_ptr<ConnectionLimits::Slot> slot);
  ~ViewerSession() override;
  // Accepts the upgrade `request` and starts reading.
  void Run(beast::http::request<beast::http::string_body> request);

  // ViewerSink, from the hub's thread.
  void SendEvent(std::shared_ptr<const std::string> message, Event kind) override;
  void SendPatch(std::shared_ptr<const live::LayerPatch> patch) override;
  void SendLatest(Latest kind, std::shared_ptr<const std::string> message) override;

  // Merges patches in order into one (later values win), indices ascending.
  static live::LayerPatch Merge(const std::vector<std::shared_ptr<const live::LayerPatch>>& patches);

 private:
  void OnAccept(beast::error_code ec);
  void Read();
  void OnRead(beast::error_code ec, size_t bytes);
  void WriteNext();
  void OnWrite(beast::error_code ec, size_t bytes);
  size_t QueuedBytes() const;
  // Says why, then closes: the status goes first when it can, the reason in the close frame anyway.
  void TooSlow(const std::string& why);
  void CloseWith(beast::websocket::close_code code, const std::string& reason);
  void DrainThenClose(int polls_left);
  void WatchSlowness();

  WebSocket ws_;
  SharedState& shared_;
  std::unique_ptr<ConnectionLimits::Slot> slot_;
  beast::flat_buffer buffer_;
  asio::steady_timer watchdog_, close_timer_;
  beast::websocket::close_code close_code_ = beast::websocket::close_code::normal;
  std::string close_reason_;

  // On the strand.
  // Each with whether it counts against the queue's bounds: a snapshot and
  // its tiles do not (they are bounded by --max-map-cells, and may be
  // larger; a viewer that does not read them is cut by the write watchdog).
  // A new snapshot drops the one still waiting, with its tiles: at most one
  // is queued, however often a viewer subscribes without reading.
  struct Queued {
    std::shared_ptr<const std::string> message;
    Event kind;
  };
  void Push(std::shared_ptr<const std::string> message, Event kind);
  std::deque<Queued> events_;
  size_t counted_events_ = 0;  // of kind kOther
  std::vector<std::shared_ptr<const live::LayerPatch>> patches_;
  size_t patch_cells_ = 0;
  std::shared_ptr<const std::string> sources_, robots_;
  std::shared_ptr<const std::string> writing_;  // the message being written; null when idle
  std::chrono::steady_clock::time_point write_started_;
  bool closing_ = false, open_ = false;
  std::string url_site_;  // the upgrade URL's ?site= ("" when absent): the only site it may subscribe to
};

}  // namespace sonomap::net
