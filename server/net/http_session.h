#pragma once
// One HTTP connection (Beast's advanced server): requests are read one at a
// time with a body limit and a timeout and answered in order on the
// connection's strand; REST and /metrics go to api::RestApi, other paths to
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

namespace sonomap::net {

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(boost::asio::ip::tcp::socket socket, SharedState& shared, std::unique_ptr<ConnectionLimits::Slot> slot);
  ~HttpSession();
  void Start();

 private:
  using Request = boost::beast::http::request<boost::beast::http::string_body>;
  using StringResponse = boost::beast::http::response<boost::beast::http::string_body>;
  void OnHandshake(boost::beast::error_code ec);
  void Read();
  void OnRead(boost::beast::error_code ec, size_t bytes);
  void SignIn(const std::string& path, const std::optional<Principal>& who, const std::string& cookie);
  // A static file under --web; "/" is index.html.
  void ServeFile(boost::beast::http::verb method, const std::string& target);
  StringResponse Reply(int status, std::string body, const std::string& type);
  StringResponse JsonError(int status, const std::string& message);
  void Respond(StringResponse res);
  void OnWrite(bool keep_alive, boost::beast::error_code ec, size_t bytes);
  void Close();

  MaybeTlsStream stream_;
  boost::beast::flat_buffer buffer_;
  std::optional<boost::beast::http::request_parser<boost::beast::http::string_body>> parser_;
  std::shared_ptr<StringResponse> response_;
  std::shared_ptr<boost::beast::http::response<boost::beast::http::file_body>> file_response_;
  SharedState& shared_;
  std::unique_ptr<ConnectionLimits::Slot> slot_;  // handed on to an AgentSession on upgrade
};

}  // namespace sonomap::net
