#include "server/net/http_session.h"

#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <boost/beast/version.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/json.hpp>
#include <cstring>

#include "common/json_text.h"
#include "common/version.h"
#include "server/net/agent_session.h"
#include "server/net/request_checks.h"
#include "server/net/static_files.h"
#include "server/net/viewer_session.h"

namespace sonomap::net {

HttpSession::HttpSession(tcp::socket socket, SharedState& shared, std::unique_ptr<ConnectionLimits::Slot> slot)
    : stream_(std::move(socket), shared.tls), shared_(shared), slot_(std::move(slot)) {
  ++shared_.metrics.connections;
}

HttpSession::~HttpSession() { --shared_.metrics.connections; }

void HttpSession::Start() {
  if (!stream_.is_tls())
    return asio::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::Read, shared_from_this()));
  // The handshake is bounded like a request: a client that never finishes it
  // holds its connection slot no longer than an idle one.
  beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(shared_.options.timeout_s));
  stream_.tls().async_handshake(asio::ssl::stream_base::server,
                                beast::bind_front_handler(&HttpSession::OnHandshake, shared_from_this()));
}

void HttpSession::OnHandshake(beast::error_code ec) {
  if (ec) {
    ++shared_.metrics.tls_handshake_failures;  // a plain-HTTP client, a distrusted certificate, a scanner
    return;
  }
  Read();
}

void HttpSession::Read() {
  parser_.emplace();
  parser_->body_limit(shared_.options.body_limit);
  parser_->header_limit(static_cast<std::uint32_t>(shared_.options.header_limit));
  beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(shared_.options.timeout_s));
  http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::OnRead, shared_from_this()));
}

void HttpSession::OnRead(beast::error_code ec, size_t) {
  if (ec == http::error::end_of_stream) return Close();
  if (ec == http::error::body_limit)
    return Respond(JsonError(413, "request body over " + std::to_string(shared_.options.body_limit) + " bytes"));
  if (ec == http::error::header_limit)
    return Respond(JsonError(431, "request headers over " + std::to_string(shared_.options.header_limit) + " bytes"));
  if (ec) return;  // timeout, reset, malformed: drop the connection
  ++shared_.metrics.http_requests;
  const auto& req = parser_->get();
  // Without --auth every loopback client is admin: answer only requests that
  // name this machine (DNS rebinding), and never a browser sent by another site.
  if (!shared_.auth.enabled() && !IsLoopbackHostHeader(req[http::field::host]))
    return Respond(JsonError(403, "Host \"" + std::string(req[http::field::host]) +
                                      "\" is not accepted: without --auth this server answers loopback names only"));
  const bool writes = req.method() != http::verb::get && req.method() != http::verb::head;
  if ((websocket::is_upgrade(req) || writes) && !OriginMatchesHost(req[http::field::origin], req[http::field::host]))
    return Respond(JsonError(403, "Origin \"" + std::string(req[http::field::origin]) + "\" is not this server's"));
  const std::string token = BearerToken(req[http::field::authorization]);
  // Who asks: a bearer token, else a viewer's sign-in cookie (auth.h).
  const std::string cookie = CookieValue(req[http::field::cookie], LoginSessions::kCookie);
  std::optional<Principal> who;
  bool by_cookie = false;
  if (!shared_.auth.enabled()) {
    who = Principal{Role::kAdmin, ""};
  } else if (!token.empty()) {
    who = shared_.auth.Check(token);
  } else if (!cookie.empty()) {
    who = shared_.logins.Check(cookie);
    by_cookie = who.has_value();
  }
  // A browser sends its cookie with whatever request a page makes, another
  // site's page too: a cookie opens a WebSocket or changes state only from a
  // page that says it is this server's own (cross-site WebSocket hijacking).
  if (by_cookie && (websocket::is_upgrade(req) || writes) && req[http::field::origin].empty())
    return Respond(JsonError(403, "a signed-in browser request that opens a WebSocket or changes state must carry this "
                                  "server's Origin"));
  const std::string target(req.target());
  const std::string path = target.substr(0, target.find('?'));
  if (websocket::is_upgrade(req)) {
    if (path == "/ws/viewer") {
      if (!who || who->role == Role::kAgent) {
        ++shared_.metrics.auth_failures;
        return Respond(JsonError(401, who ? "an agent token may not watch the maps" : "a viewer or admin token (or sign-in) is required"));
      }
      beast::get_lowest_layer(stream_).expires_never();
      std::make_shared<ViewerSession>(std::move(stream_), shared_, std::move(slot_))->Run(parser_->release());
      return;
    }
    if (path != "/ws/agent")
      return Respond(JsonError(404, "no WebSocket endpoint here; agents use /ws/agent, viewers /ws/viewer"));
    // The agent authenticates in its Hello, or already here with a bearer
    // header (then its Hello may carry a large map); the connection becomes
    // an agent session.
    std::optional<Principal> upgrade_principal;
    if (!token.empty()) {
      upgrade_principal = shared_.auth.Check(token);
      if (!upgrade_principal || upgrade_principal->role == Role::kViewer) {
        ++shared_.metrics.auth_failures;
        return Respond(JsonError(401, upgrade_principal ? "a viewer token may not stream frames" : "token refused"));
      }
    }
    beast::get_lowest_layer(stream_).expires_never();
    std::make_shared<AgentSession>(std::move(stream_), shared_, std::move(slot_), upgrade_principal)
        ->Run(parser_->release());
    return;
  }
  if (path == "/api/v1/login" || path == "/api/v1/logout" || path == "/api/v1/whoami") return SignIn(path, who, cookie);
  // The viewer's files hold no data and include its sign-in form: served to
  // anyone. What they fetch (REST, /ws/viewer) is checked.
  if (!shared_.options.web_root.empty() && path.rfind("/api/", 0) != 0 && path != "/metrics") return ServeFile(req.method(), target);
  // Viewers and admins may read, admins change; with --auth a token or a
  // sign-in is required (health excepted, for orchestrators' probes).
  bool admin = !shared_.auth.enabled();
  if (shared_.auth.enabled() && path != "/api/v1/health") {
    if (!who || who->role == Role::kAgent) {
      ++shared_.metrics.auth_failures;
      return Respond(JsonError(401, who ? "an agent token may not read the maps" : "a viewer or admin token is required"));
    }
    admin = who->role == Role::kAdmin;
  }
  api::RestRequest request{std::string(req.method_string()), target, req.body(), std::string(req[http::field::accept]), admin};
  // On a REST worker: a request that reads for seconds (a long session's
  // frames, a big timeline) holds no I/O thread, so agents' acks and the
  // viewers' channels go on. The reply comes back to this connection's strand.
  asio::post(*shared_.rest_workers, [self = shared_from_this(), request = std::move(request)] {
    api::RestResponse response = self->shared_.rest.Handle(request);
    asio::post(self->stream_.get_executor(),
               [self, response = std::move(response)]() mutable { self->RespondRest(std::move(response)); });
  });
}

void HttpSession::RespondRest(api::RestResponse r) {
  StringResponse res = Reply(r.status, std::move(r.body), r.content_type);
  if (!r.content_disposition.empty()) res.set(http::field::content_disposition, r.content_disposition);
  Respond(std::move(res));
}

// POST /api/v1/login {"token": "..."} signs a browser in (a cookie), POST
// /api/v1/logout out; GET /api/v1/whoami says who the request is.
void HttpSession::SignIn(const std::string& path, const std::optional<Principal>& who, const std::string& cookie) {
  const auto& req = parser_->get();
  const auto role_name = [](Role r) { return r == Role::kAdmin ? "admin" : r == Role::kViewer ? "viewer" : "agent"; };
  if (path == "/api/v1/whoami") {
    if (req.method() != http::verb::get) return Respond(JsonError(405, "only GET"));
    // Always 200: a signed-out browser is an answer, not an error (nor a red line in its console).
    boost::json::object body{{"auth", shared_.auth.enabled()}, {"signed_in", who.has_value()}};
    if (who) body["role"] = role_name(who->role);
    return Respond(Reply(200, JsonText(body) + "\n", "application/json"));
  }
  if (req.method() != http::verb::post) return Respond(JsonError(405, "only POST"));
  if (path == "/api/v1/logout") {
    if (!cookie.empty()) shared_.logins.Remove(cookie);
    StringResponse res = Reply(200, "{\"signed_out\":true}\n", "application/json");
    res.set(http::field::set_cookie,
            std::string(LoginSessions::kCookie) + "=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0" + (shared_.tls ? "; Secure" : ""));
    return Respond(std::move(res));
  }
  if (!shared_.auth.enabled())
    return Respond(Reply(200, "{\"auth\":false,\"role\":\"admin\"}\n", "application/json"));  // nothing to sign in to
  boost::system::error_code ec;
  const boost::json::value body = boost::json::parse(req.body(), ec);
  const boost::json::string* presented = !ec && body.is_object() && body.as_object().contains("token")
                                             ? body.as_object().at("token").if_string()
                                             : nullptr;
  if (!presented) return Respond(JsonError(400, "body: expected {\"token\": \"...\"}"));
  const std::string address = slot_ ? slot_->address() : "?";
  if (const int wait = shared_.sign_in_throttle.WaitSeconds(address); wait > 0) {
    ++shared_.metrics.auth_failures;
    StringResponse res = JsonError(429, "too many wrong sign-ins from this address; try again in " + std::to_string(wait) + " s");
    res.set(http::field::retry_after, std::to_string(wait));
    return Respond(std::move(res));
  }
  const auto principal = shared_.auth.Check(std::string(presented->c_str()));
  if (!principal) {
    ++shared_.metrics.auth_failures;
    shared_.sign_in_throttle.Failed(address);
    return Respond(JsonError(401, "token refused"));
  }
  shared_.sign_in_throttle.Succeeded(address);
  if (principal->role == Role::kAgent) {
    ++shared_.metrics.auth_failures;
    return Respond(JsonError(403, "an agent token cannot sign in to the viewer"));
  }
  const std::string id = shared_.logins.Create(*principal, std::string(presented->c_str()));
  if (id.empty()) return Respond(JsonError(503, "too many signed-in browsers; try again later"));
  ++shared_.metrics.logins;
  StringResponse res = Reply(200,
                             JsonText(boost::json::object{{"role", role_name(principal->role)},
                                                                        {"expires_in_s", shared_.logins.ttl_s()}}) + "\n",
                             "application/json");
  // Secure over TLS: the browser never sends it back in the clear.
  res.set(http::field::set_cookie, std::string(LoginSessions::kCookie) + "=" + id +
                                       "; HttpOnly; SameSite=Strict; Path=/; Max-Age=" + std::to_string(shared_.logins.ttl_s()) +
                                       (shared_.tls ? "; Secure" : ""));
  Respond(std::move(res));
}

// A static file under --web (static_files.h decides which, if any).
void HttpSession::ServeFile(http::verb method, const std::string& target) {
  if (method != http::verb::get && method != http::verb::head) return Respond(JsonError(405, "only GET"));
  const StaticTarget where = ResolveStaticTarget(shared_.options.web_root, target);
  if (where.kind == StaticTarget::Kind::kError) return Respond(JsonError(where.status, where.message));
  if (where.kind == StaticTarget::Kind::kRedirect) {
    StringResponse res = JsonError(301, "moved to " + where.path);
    res.set(http::field::location, where.path);
    return Respond(std::move(res));
  }
  const std::string& path = where.path;
  beast::error_code ec;
  http::file_body::value_type body;
  body.open(path.c_str(), beast::file_mode::scan, ec);
  if (ec) return Respond(JsonError(404, "cannot read " + target.substr(0, target.find('?'))));
  static const std::pair<const char*, const char*> kTypes[] = {
      {".html", "text/html"}, {".js", "text/javascript"}, {".css", "text/css"}, {".json", "application/json"},
      {".png", "image/png"}, {".svg", "image/svg+xml"}, {".wasm", "application/wasm"}};
  std::string type = "application/octet-stream";
  for (const auto& [ext, t] : kTypes)
    if (path.size() >= std::strlen(ext) && path.compare(path.size() - std::strlen(ext), std::string::npos, ext) == 0) type = t;
  auto res = std::make_shared<http::response<http::file_body>>(http::status::ok, 11);
  res->set(http::field::server, std::string("sonomap-server/") + kVersion);
  res->set(http::field::content_type, type);
  if (shared_.tls) res->set(http::field::strict_transport_security, "max-age=31536000");
  res->keep_alive(parser_->get().keep_alive());
  res->body() = std::move(body);
  res->prepare_payload();
  file_response_ = res;
  http::async_write(stream_, *res, beast::bind_front_handler(&HttpSession::OnWrite, shared_from_this(), res->keep_alive()));
}

HttpSession::StringResponse HttpSession::JsonError(int status, const std::string& message) {
  // Through the JSON writer: a message quoting the request cannot inject keys.
  return Reply(status, JsonText(boost::json::object{{"error", message}}) + "\n", "application/json");
}

HttpSession::StringResponse HttpSession::Reply(int status, std::string body, const std::string& type) {
  http::response<http::string_body> res{static_cast<http::status>(status), 11};
  res.set(http::field::server, std::string("sonomap-server/") + kVersion);
  res.set(http::field::content_type, type);
  // Over TLS, browsers are told to use nothing else for this host (a year).
  if (shared_.tls) res.set(http::field::strict_transport_security, "max-age=31536000");
  res.keep_alive(parser_ && parser_->is_header_done() ? parser_->get().keep_alive() : false);
  res.body() = std::move(body);
  res.prepare_payload();
  return res;
}

void HttpSession::Respond(StringResponse res) {
  response_ = std::make_shared<http::response<http::string_body>>(std::move(res));
  // The read's deadline may have passed while a REST request was answered.
  beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(shared_.options.timeout_s));
  http::async_write(stream_, *response_, beast::bind_front_handler(&HttpSession::OnWrite, shared_from_this(), response_->keep_alive()));
}

void HttpSession::OnWrite(bool keep_alive, beast::error_code ec, size_t) {
  if (ec) return;
  if (!keep_alive) return Close();
  Read();
}

void HttpSession::Close() {
  if (stream_.is_tls()) {
    // close_notify, then the socket closes when the session is released.
    beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(shared_.options.timeout_s));
    stream_.tls().async_shutdown([self = shared_from_this()](beast::error_code) {});
    return;
  }
  beast::error_code ec;
  beast::get_lowest_layer(stream_).socket().shutdown(tcp::socket::shutdown_send, ec);
}

}  // namespace sonomap::net
