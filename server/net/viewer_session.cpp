#include "server/net/viewer_session.h"

#include <boost/asio/post.hpp>

#include <algorithm>
#include <numeric>

#include "server/net/request_checks.h"
#include "sonomap/v1/viewer.pb.h"

namespace sonomap::net {

ViewerSession::ViewerSession(MaybeTlsStream stream, SharedState& shared, std::unique_ptr<ConnectionLimits::Slot> slot)
    : ws_(std::move(stream)), shared_(shared), slot_(std::move(slot)), watchdog_(ws_.get_executor()), close_timer_(ws_.get_executor()) {
  ++shared_.metrics.connections;
  ++shared_.metrics.viewers;
}

ViewerSession::~ViewerSession() {
  if (shared_.viewer_hub) shared_.viewer_hub->Unsubscribe(this);
  --shared_.metrics.connections;
  --shared_.metrics.viewers;
}

void ViewerSession::Run(http::request<http::string_body> request) {
  url_site_ = QuerySite(request.target());
  beast::error_code ec;
  beast::get_lowest_layer(ws_).socket().set_option(tcp::no_delay(true), ec);
  ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
  ws_.read_message_max(4096);  // a Subscribe is a few dozen bytes
  ws_.binary(true);
  ws_.async_accept(request, beast::bind_front_handler(&ViewerSession::OnAccept, shared_from_this()));
}

void ViewerSession::OnAccept(beast::error_code ec) {
  if (ec) return;
  open_ = true;
  WatchSlowness();
  Read();
}

void ViewerSession::Read() {
  ws_.async_read(buffer_, beast::bind_front_handler(&ViewerSession::OnRead, shared_from_this()));
}

void ViewerSession::OnRead(beast::error_code ec, size_t) {
  if (ec) {
    open_ = false;
    watchdog_.cancel();
    return;  // closed, reset, or a message over the limit: the connection is over
  }
  v1::ViewerRequest request;
  const bool parsed = ws_.got_binary() && request.ParseFromArray(buffer_.data().data(), static_cast<int>(buffer_.size()));
  buffer_.consume(buffer_.size());
  if (!parsed || !request.has_subscribe()) {
    ++shared_.metrics.bad_messages;
    v1::ViewerMessage m;
    m.mutable_status()->set_level(v1::ServerStatus::CLOSING);
    m.mutable_status()->set_message("expected a binary sonomap.v1.ViewerRequest with a subscribe");
    Push(std::make_shared<const std::string>(m.SerializeAsString()), Event::kOther);
    if (!writing_) WriteNext();
    return CloseWith(websocket::close_code::policy_error, "expected a ViewerRequest with a subscribe");
  }
  if (!shared_.viewer_hub) {
    v1::ViewerMessage m;
    m.mutable_status()->set_level(v1::ServerStatus::WARNING);
    m.mutable_status()->set_message("this server keeps no maps");
    Push(std::make_shared<const std::string>(m.SerializeAsString()), Event::kOther);
    if (!writing_) WriteNext();
  } else if (const auto& s = request.subscribe(); !url_site_.empty() && s.site() != url_site_) {
    // A proxy routed this connection to the server of the URL's site; another
    // site may live on another server.
    v1::ViewerMessage m;
    m.mutable_status()->set_level(v1::ServerStatus::WARNING);
    m.mutable_status()->set_message("site \"" + s.site() + "\" is not this connection's site=\"" + url_site_ +
                                    "\": open /ws/viewer?site=" + s.site() + " for it");
    Push(std::make_shared<const std::string>(m.SerializeAsString()), Event::kOther);
    if (!writing_) WriteNext();
  } else {
    shared_.viewer_hub->Subscribe(shared_from_this(), s.site(), s.engine(), s.layer());
  }
  Read();
}

void ViewerSession::SendEvent(std::shared_ptr<const std::string> message, Event kind) {
  asio::post(ws_.get_executor(), [self = shared_from_this(), message = std::move(message), kind]() mutable {
    if (self->closing_) return;
    if (kind == Event::kSnapshot) {  // it holds everything pending; what was queued for the old subscription is moot
      self->patches_.clear();
      self->patch_cells_ = 0;
      self->sources_.reset();
      self->robots_.reset();
    }
    self->Push(std::move(message), kind);
    if (self->counted_events_ > self->shared_.options.viewer_queue_messages)
      return self->TooSlow(std::to_string(self->counted_events_) + " messages waiting");
    if (self->QueuedBytes() > self->shared_.options.viewer_queue_bytes)
      return self->TooSlow(std::to_string(self->QueuedBytes()) + " bytes waiting");
    if (!self->writing_) self->WriteNext();
  });
}

void ViewerSession::SendPatch(std::shared_ptr<const live::LayerPatch> patch) {
  asio::post(ws_.get_executor(), [self = shared_from_this(), patch = std::move(patch)]() mutable {
    if (self->closing_) return;
    self->patch_cells_ += patch->indices.size();
    self->patches_.push_back(std::move(patch));
    // What waits is at most about one grid: merged as soon as it would be more.
    if (self->patches_.size() > 1 && self->patch_cells_ > self->patches_.back()->indices.size() * 2 + 4096) {
      auto merged = std::make_shared<const live::LayerPatch>(Merge(self->patches_));
      self->patches_.assign(1, merged);
      self->patch_cells_ = merged->indices.size();
      ++self->shared_.metrics.viewer_patches_coalesced;
    }
    if (self->QueuedBytes() > self->shared_.options.viewer_queue_bytes)
      return self->TooSlow(std::to_string(self->QueuedBytes()) + " bytes waiting");
    if (!self->writing_) self->WriteNext();
  });
}

void ViewerSession::SendLatest(Latest kind, std::shared_ptr<const std::string> message) {
  asio::post(ws_.get_executor(), [self = shared_from_this(), kind, message = std::move(message)]() mutable {
    if (self->closing_) return;
    (kind == Latest::kSources ? self->sources_ : self->robots_) = std::move(message);
    if (!self->writing_) self->WriteNext();
  });
}

live::LayerPatch ViewerSession::Merge(const std::vector<std::shared_ptr<const live::LayerPatch>>& patches) {
  live::LayerPatch out;
  if (patches.empty()) return out;
  out.engine = patches.back()->engine;
  out.layer = patches.back()->layer;
  out.version = patches.back()->version;
  // (index, patch order, value): sorted by index, the last patch's value kept.
  std::vector<std::tuple<uint32_t, size_t, float>> all;
  size_t n = 0;
  for (const auto& p : patches) n += p->indices.size();
  all.reserve(n);
  for (size_t k = 0; k < patches.size(); ++k) {
    out.newest_received_unix_ms = std::max(out.newest_received_unix_ms, patches[k]->newest_received_unix_ms);
    for (size_t i = 0; i < patches[k]->indices.size(); ++i) all.emplace_back(patches[k]->indices[i], k, patches[k]->values[i]);
  }
  std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
    return std::get<0>(a) != std::get<0>(b) ? std::get<0>(a) < std::get<0>(b) : std::get<1>(a) < std::get<1>(b);
  });
  for (size_t i = 0; i < all.size(); ++i) {
    if (i + 1 < all.size() && std::get<0>(all[i + 1]) == std::get<0>(all[i])) continue;  // a later value follows
    out.indices.push_back(std::get<0>(all[i]));
    out.values.push_back(std::get<2>(all[i]));
  }
  return out;
}

void ViewerSession::Push(std::shared_ptr<const std::string> message, Event kind) {
  if (kind == Event::kSnapshot)
    std::erase_if(events_, [](const Queued& q) { return q.kind != Event::kOther; });
  counted_events_ += kind == Event::kOther;
  events_.push_back({std::move(message), kind});
}

size_t ViewerSession::QueuedBytes() const {
  size_t bytes = patch_cells_ * 8;
  for (const auto& e : events_)
    if (e.kind == Event::kOther) bytes += e.message->size();
  if (sources_) bytes += sources_->size();
  if (robots_) bytes += robots_->size();
  return bytes;
}

void ViewerSession::WriteNext() {
  if (writing_ || !open_) return;
  // Events first (a snapshot must precede the deltas on it), then the layer,
  // then sources and robots.
  if (!events_.empty()) {
    writing_ = std::move(events_.front().message);
    counted_events_ -= events_.front().kind == Event::kOther;
    events_.pop_front();
  } else if (!patches_.empty()) {
    const live::LayerPatch merged = patches_.size() == 1 ? *patches_.front() : Merge(patches_);
    if (patches_.size() > 1) ++shared_.metrics.viewer_patches_coalesced;
    patches_.clear();
    patch_cells_ = 0;
    v1::ViewerMessage m;
    auto& d = *m.mutable_layer_delta();
    d.set_engine(merged.engine);
    d.set_layer(merged.layer);
    d.set_layer_version(merged.version);
    d.mutable_indices()->Assign(merged.indices.begin(), merged.indices.end());
    d.mutable_values()->Assign(merged.values.begin(), merged.values.end());
    d.set_newest_received_unix_ms(merged.newest_received_unix_ms);
    writing_ = std::make_shared<const std::string>(m.SerializeAsString());
  } else if (sources_) {
    writing_ = std::move(sources_);
  } else if (robots_) {
    writing_ = std::move(robots_);
  } else {
    return;
  }
  write_started_ = std::chrono::steady_clock::now();
  ws_.async_write(asio::buffer(*writing_), beast::bind_front_handler(&ViewerSession::OnWrite, shared_from_this()));
}

void ViewerSession::OnWrite(beast::error_code ec, size_t) {
  writing_.reset();
  if (ec) {
    open_ = false;
    watchdog_.cancel();
    return;
  }
  ++shared_.metrics.viewer_messages_sent;
  WriteNext();
}

void ViewerSession::TooSlow(const std::string& why) {
  if (closing_) return;
  ++shared_.metrics.slow_viewers_closed;
  const std::string message = "this viewer is too slow to keep up (" + why + "); closing";
  // What it missed no longer matters; the status goes next if the socket still moves.
  events_.clear();
  counted_events_ = 0;
  patches_.clear();
  patch_cells_ = 0;
  sources_.reset();
  robots_.reset();
  v1::ViewerMessage m;
  m.mutable_status()->set_level(v1::ServerStatus::CLOSING);
  m.mutable_status()->set_message(message);
  Push(std::make_shared<const std::string>(m.SerializeAsString()), Event::kOther);
  if (!writing_) WriteNext();
  CloseWith(websocket::close_code::try_again_later, "too slow");
}

void ViewerSession::CloseWith(websocket::close_code code, const std::string& reason) {
  if (closing_) return;
  closing_ = true;
  close_code_ = code;
  close_reason_ = reason;
  DrainThenClose(static_cast<int>(shared_.options.viewer_slow_timeout_s * 20));
}

// The close frame goes after what is being written and the status (one
// write at a time on a WebSocket); a socket that does not drain in time is cut.
void ViewerSession::DrainThenClose(int polls_left) {
  if (!open_) return;
  if (!writing_ && events_.empty()) {
    ws_.async_close(websocket::close_reason(close_code_, close_reason_), [self = shared_from_this()](beast::error_code) {
      self->open_ = false;
      self->watchdog_.cancel();
    });
    return;
  }
  if (polls_left <= 0) {
    beast::error_code ignored;
    beast::get_lowest_layer(ws_).socket().close(ignored);
    return;
  }
  close_timer_.expires_after(std::chrono::milliseconds(50));
  close_timer_.async_wait([self = shared_from_this(), polls_left](beast::error_code ec) {
    if (!ec) self->DrainThenClose(polls_left - 1);
  });
}

void ViewerSession::WatchSlowness() {
  watchdog_.expires_after(std::chrono::seconds(1));
  watchdog_.async_wait([weak = weak_from_this()](beast::error_code ec) {
    auto self = weak.lock();
    if (ec || !self || !self->open_) return;
    if (self->writing_ && std::chrono::steady_clock::now() - self->write_started_ >
                               std::chrono::duration<double>(self->shared_.options.viewer_slow_timeout_s)) {
      if (self->closing_) {  // told already, and still stuck: cut
        beast::error_code ignored;
        beast::get_lowest_layer(self->ws_).socket().close(ignored);
        return;
      }
      self->TooSlow("a write took over " + std::to_string(static_cast<int>(self->shared_.options.viewer_slow_timeout_s)) + " s");
    }
    self->WatchSlowness();
  });
}

}  // namespace sonomap::net
