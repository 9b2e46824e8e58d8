#pragma once
// The namespace aliases of the server's Beast sessions, in one place (as
// Beast's chat-multi example keeps them in its net.hpp), and only inside
// sonomap::net.

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

namespace sonomap::net {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;

}  // namespace sonomap::net
