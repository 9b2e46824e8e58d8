#pragma once
// One HTTP connection (Beast's advanced server): requests are read one at a
// time with a body limit and a timeout and answered in order on the
// connection's strand; REST and /metrics go to api::RestApi (on a REST
// worker, the reply posted back to the strand), other paths to
// the --web folder; an upgrade to /ws/agent becomes an AgentSession, one
// to /ws/viewer a ViewerSession; sign-in and out set the viewer's cookie. Errors
// end the connection quietly: nothing throws out of a handler.

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <memory>
#include <optional>
#include <string>

#include "common/beast/maybe_tls_stream.h"
#include "server/net/shared_state.h"
#include "server/net/aliases.h"

namespace sonomap::net {

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(asio::ip::tcp::socket socket, SharedState& shared, std::unique_ptr<ConnectionLimits::Slot> slot);
  ~HttpSession();
  void Start();

 private:
  using Request = beast::http::request<beast::http::string_body>;
  using StringResponse = beast::http::response<beast::http::string_body>;
  void OnHandshake(beast::error_code ec);
  void Read();
  void OnRead(beast::error_code ec, size_t bytes);
  void SignIn(const std::string& path, const std::optional<Principal>& who, const std::string& cookie);
  // A static file under --web; "/" is index.html.
  void ServeFile(beast::http::verb method, const std::string& target);
  StringResponse Reply(int status, std::string body, const std::string& type);
  StringResponse JsonError(int status, const std::string& message);
  void Respond(StringResponse res);
  void RespondRest(api::RestResponse r);
  void OnWrite(bool keep_alive, beast::error_code ec, size_t bytes);
  void Close();

  MaybeTlsStream stream_;
  beast::flat_buffer buffer_;
  std::optional<beast::http::request_parser<beast::http::string_body>> parser_;
  std::shared_ptr<StringResponse> response_;
  std::shared_ptr<beast::http::response<beast::http::file_body>> file_response_;
  SharedState& shared_;
  std::unique_ptr<ConnectionLimits::Slot> slot_;  // handed on to an AgentSession on upgrade
};

}  // namespace sonomap::net
