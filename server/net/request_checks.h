#pragma once
// What the server checks in a request's headers before anything else:
// credentials (a bearer token), and where a browser request comes from
// (Origin, Host), so that a web page the operator happens to visit cannot
// drive the server through the operator's browser (cross-site WebSocket
// hijacking, CSRF) nor read it by DNS rebinding.

#include <string>
#include <string_view>

namespace sonomap::net {

// The token of `Authorization: Bearer TOKEN`; the scheme is case-insensitive
// (RFC 7235). "" when the header is absent or another scheme.
std::string BearerToken(std::string_view authorization);

// A Host header naming this machine's loopback interface: localhost,
// 127.0.0.0/8 or [::1], with or without a port. Without --auth the server
// answers only these (a rebinding DNS name resolves to 127.0.0.1 but still
// says its own name in Host).
bool IsLoopbackHostHeader(std::string_view host);

// True when a browser's Origin header names the same host and port as the
// request's Host (scheme http or https). Absent Origin (non-browser
// clients: agents, curl) passes: only browsers send it, and they always do
// on WebSocket upgrades and cross-site writes.
bool OriginMatchesHost(std::string_view origin, std::string_view host);

// The `site` query parameter of a request target ("" when absent). A proxy
// in front of several servers routes WebSockets by it (deploy/shards/): the
// agent's and the viewer's sessions then hold to that site, so what the
// proxy routed is what the server serves.
std::string QuerySite(std::string_view target);

}  // namespace sonomap::net
