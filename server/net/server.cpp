#include "server/net/server.h"

#include <boost/asio/signal_set.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/version.hpp>

#include "common/version.h"

namespace sonomap::net {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;

// One HTTP connection. Requests are read one at a time and answered in order;
// everything runs on the connection's strand. Errors end the connection
// quietly (nothing throws out of a handler).
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket socket, const ServerOptions& options, const Auth& auth, api::RestApi& rest,
              api::Metrics& metrics)
      : stream_(std::move(socket)), options_(options), auth_(auth), rest_(rest), metrics_(metrics) {
    ++metrics_.connections;
  }
  ~HttpSession() { --metrics_.connections; }

  void Start() {
    asio::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::Read, shared_from_this()));
  }

 private:
  void Read() {
    parser_.emplace();
    parser_->body_limit(options_.body_limit);
    stream_.expires_after(std::chrono::seconds(options_.timeout_s));
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::OnRead, shared_from_this()));
  }

  void OnRead(beast::error_code ec, size_t) {
    if (ec == http::error::end_of_stream) return Close();
    if (ec == http::error::body_limit) return Respond(Reply(413, "{\"error\": \"request body too large\"}\n", "application/json"));
    if (ec) return;  // timeout, reset, malformed: drop the connection
    ++metrics_.http_requests;
    const auto& req = parser_->get();
    // Viewers and admins may read; with --auth a bearer token is required.
    if (auth_.enabled()) {
      std::string token;
      const auto h = req[http::field::authorization];
      if (h.starts_with("Bearer ")) token = std::string(h.substr(7));
      const auto who = auth_.Check(token);
      if (!who || who->role == Role::kAgent) {
        ++metrics_.auth_failures;
        return Respond(Reply(401, "{\"error\": \"a viewer or admin token is required\"}\n", "application/json"));
      }
    }
    const api::RestResponse r = rest_.Handle(std::string(req.method_string()), std::string(req.target()));
    Respond(Reply(r.status, r.body, r.content_type));
  }

  http::response<http::string_body> Reply(int status, std::string body, const std::string& type) {
    http::response<http::string_body> res{static_cast<http::status>(status), 11};
    res.set(http::field::server, std::string("sonomap-server/") + kVersion);
    res.set(http::field::content_type, type);
    res.keep_alive(parser_ && parser_->is_header_done() ? parser_->get().keep_alive() : false);
    res.body() = std::move(body);
    res.prepare_payload();
    return res;
  }

  void Respond(http::response<http::string_body> res) {
    response_ = std::make_shared<http::response<http::string_body>>(std::move(res));
    http::async_write(stream_, *response_, beast::bind_front_handler(&HttpSession::OnWrite, shared_from_this(), response_->keep_alive()));
  }

  void OnWrite(bool keep_alive, beast::error_code ec, size_t) {
    if (ec) return;
    if (!keep_alive) return Close();
    Read();
  }

  void Close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<http::response<http::string_body>> response_;
  const ServerOptions& options_;
  const Auth& auth_;
  api::RestApi& rest_;
  api::Metrics& metrics_;
};

}  // namespace

class Server::Listener : public std::enable_shared_from_this<Server::Listener> {
 public:
  Listener(Server& server) : server_(server), acceptor_(asio::make_strand(server.io_)) {}

  Result<uint16_t> Bind() {
    beast::error_code ec;
    const auto address = asio::ip::make_address(server_.options_.host == "localhost" ? "127.0.0.1" : server_.options_.host, ec);
    if (ec) return Status::Error("--listen: \"" + server_.options_.host + "\" is not an IP address");
    const tcp::endpoint endpoint(address, server_.options_.port);
    acceptor_.open(endpoint.protocol(), ec);
    if (!ec) acceptor_.set_option(asio::socket_base::reuse_address(true), ec);
    if (!ec) acceptor_.bind(endpoint, ec);
    if (!ec) acceptor_.listen(asio::socket_base::max_listen_connections, ec);
    if (ec) return Status::Error("--listen " + server_.options_.host + ":" + std::to_string(server_.options_.port) + ": " + ec.message());
    return acceptor_.local_endpoint().port();
  }
  void Accept() {
    acceptor_.async_accept(asio::make_strand(server_.io_), beast::bind_front_handler(&Listener::OnAccept, shared_from_this()));
  }
  void Close() {
    asio::post(acceptor_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      self->acceptor_.close(ec);
    });
  }

 private:
  void OnAccept(beast::error_code ec, tcp::socket socket) {
    if (ec == asio::error::operation_aborted || !acceptor_.is_open()) return;
    if (!ec)
      std::make_shared<HttpSession>(std::move(socket), server_.options_, server_.auth_, server_.rest_, server_.metrics_)->Start();
    Accept();
  }
  Server& server_;
  tcp::acceptor acceptor_;
};

bool IsLoopback(const std::string& host) {
  if (host == "localhost") return true;
  beast::error_code ec;
  const auto a = asio::ip::make_address(host, ec);
  return !ec && a.is_loopback();
}

Server::Server(ServerOptions options, Auth auth, api::RestApi& rest, api::Metrics& metrics)
    : options_(std::move(options)), auth_(std::move(auth)), rest_(rest), metrics_(metrics), io_(options_.threads) {}

Server::~Server() = default;

Result<uint16_t> Server::Bind() {
  listener_ = std::make_shared<Listener>(*this);
  return listener_->Bind();
}

void Server::Run() {
  asio::signal_set signals(io_, SIGINT, SIGTERM);
  signals.async_wait([this](beast::error_code, int) { Stop(); });
  listener_->Accept();
  std::vector<std::thread> threads;
  for (int i = 1; i < options_.threads; ++i) threads.emplace_back([this] { io_.run(); });
  io_.run();
  for (auto& t : threads) t.join();
}

void Server::Stop() {
  if (listener_) listener_->Close();
  // Open keep-alive connections would keep run() going; stop the loop once
  // the listener is closed (requests in flight are abandoned).
  io_.stop();
}

}  // namespace sonomap::net
