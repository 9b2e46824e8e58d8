#include "server/net/peer_directory.h"

#include "common/host_port.h"

// g++ 12 takes Asio's coroutine frames, which are allocated and freed by the
// frame's own operator new and delete, for a mismatch when it inlines the
// coroutine into its caller (a known false positive, GCC bug 109224).
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

#include <boost/asio/as_tuple.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <chrono>
#include <functional>

#include "common/names.h"
#include "common/time.h"

namespace sonomap::net {
namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;

namespace {
constexpr auto kNoThrow = asio::as_tuple(asio::use_awaitable);
constexpr size_t kMostSitesBytes = 16 << 20;  // a site list; a larger answer is not a peer's

int64_t NowUnixMs() { return ToUnixNanos(UnixClock::now()) / 1'000'000; }

using Recorder = std::function<void(bool reachable, std::string error, std::string sites_json)>;

// One peer's watch: its sites now, then every poll_s, until the I/O stops.
asio::awaitable<void> Watch(PeerShard peer, std::string token, std::chrono::milliseconds poll,
                            std::chrono::milliseconds timeout, Recorder record) {
  const auto executor = co_await asio::this_coro::executor;
  tcp::resolver resolver(executor);
  asio::steady_timer timer(executor);
  for (;;) {
    std::string error, body;
    {
      beast::tcp_stream stream(executor);
      auto [resolve_ec, endpoints] = co_await resolver.async_resolve(peer.host, std::to_string(peer.port), kNoThrow);
      beast::error_code ec = resolve_ec;
      if (!ec) {
        stream.expires_after(timeout);
        auto [connect_ec, endpoint] = co_await stream.async_connect(endpoints, kNoThrow);
        ec = connect_ec;
      }
      if (!ec) {
        http::request<http::empty_body> request{http::verb::get, "/api/v1/sites?scope=local", 11};
        request.set(http::field::host, HostPort{peer.host, peer.port}.text());
        if (!token.empty()) request.set(http::field::authorization, "Bearer " + token);
        stream.expires_after(timeout);
        auto [write_ec, written] = co_await http::async_write(stream, request, kNoThrow);
        ec = write_ec;
      }
      if (!ec) {
        beast::flat_buffer buffer;
        http::response_parser<http::string_body> parser;
        parser.body_limit(kMostSitesBytes);
        stream.expires_after(timeout);
        auto [read_ec, read] = co_await http::async_read(stream, buffer, parser, kNoThrow);
        ec = read_ec;
        if (!ec && parser.get().result() != http::status::ok)
          error = "GET /api/v1/sites answered HTTP " + std::to_string(parser.get().result_int()) + ": " +
                  parser.get().body().substr(0, 200);
        else if (!ec)
          body = std::move(parser.get().body());
      }
      if (ec) error = ec == beast::error::timeout ? "no answer within " + std::to_string(timeout.count()) + " ms" : ec.message();
      if (error.empty() && (body.empty() || body.front() != '[')) error = "GET /api/v1/sites did not answer a JSON array";
    }
    record(error.empty(), error, error.empty() ? std::move(body) : std::string());
    timer.expires_after(poll);
    co_await timer.async_wait(kNoThrow);
  }
}
}  // namespace

Result<std::vector<PeerShard>> ParseShardPeers(const std::string& text) {
  std::vector<PeerShard> peers;
  size_t start = 0;
  while (start <= text.size()) {
    const size_t comma = text.find(',', start);
    const std::string part = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    start = comma == std::string::npos ? text.size() + 1 : comma + 1;
    const size_t equals = part.find('=');
    const std::string scheme = "http://";
    if (equals == std::string::npos || part.compare(equals + 1, scheme.size(), scheme) != 0)
      return Status::Error("expected NAME=http://HOST:PORT, got \"" + part + "\"");
    PeerShard peer;
    peer.name = part.substr(0, equals);
    if (!IsValidName(peer.name))
      return Status::Error("a shard's name: \"" + peer.name + "\" is not " + std::string(kNameRule));
    const std::string address = part.substr(equals + 1 + scheme.size());
    const auto host_port = ParseHostPort(address);
    if (!host_port.ok() || address.find('/') != std::string::npos)
      return Status::Error("shard \"" + peer.name + "\": expected http://HOST:PORT with a port in [1, 65535], got \"" +
                           part.substr(equals + 1) + "\"");
    peer.host = host_port->host;
    peer.port = host_port->port;
    for (const auto& other : peers)
      if (other.name == peer.name) return Status::Error("shard \"" + peer.name + "\" is named twice");
    peers.push_back(std::move(peer));
  }
  return peers;
}

struct PeerDirectory::Io {
  asio::io_context context{1};
};

PeerDirectory::PeerDirectory(std::vector<PeerShard> peers, std::string token, double poll_s, double timeout_s)
    : io_(std::make_unique<Io>()) {
  const auto poll = std::chrono::milliseconds(static_cast<int64_t>(poll_s * 1000));
  const auto timeout = std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
  for (size_t i = 0; i < peers.size(); ++i) {
    shards_.push_back(api::ShardState{peers[i].name, peers[i].url(), false, "not asked yet", 0, 0, ""});
    asio::co_spawn(io_->context,
                   Watch(peers[i], token, poll, timeout,
                         [this, i](bool reachable, std::string error, std::string sites) {
                           Record(i, reachable, std::move(error), std::move(sites));
                         }),
                   asio::detached);
  }
  thread_ = std::thread([this] { io_->context.run(); });
}

PeerDirectory::~PeerDirectory() {
  io_->context.stop();
  thread_.join();
}

void PeerDirectory::Record(size_t peer, bool reachable, std::string error, std::string sites_json) {
  std::lock_guard<std::mutex> lock(mutex_);
  api::ShardState& s = shards_[peer];
  s.checked_unix_ms = NowUnixMs();
  s.reachable = reachable;
  s.error = std::move(error);
  if (reachable) {
    s.answered_unix_ms = s.checked_unix_ms;
    s.sites_json = std::move(sites_json);  // unreachable: its last sites stay
  }
}

std::vector<api::ShardState> PeerDirectory::Shards() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return shards_;
}

}  // namespace sonomap::net
