#pragma once
// "HOST:PORT" as people write it in settings and URLs: a name, an IPv4
// address, or an IPv6 address in brackets ("[::1]:8080"; the host is then
// "::1", as a resolver takes it). One parser for --listen, --shard-peers and
// the agent's --server, so that each accepts what the others do.

#include <cstdint>
#include <string>
#include <string_view>

#include "common/status.h"

namespace sonomap {

struct HostPort {
  std::string host;  // without brackets
  uint16_t port = 0;
  // Back to text, in brackets again where the host is an IPv6 address (for
  // a URL or a Host header).
  std::string text() const;
};

// `min_port`: 0 where port 0 means "pick a free one" (an address to listen
// on), else 1. The error says what was expected and what came; callers put
// the setting's name before it.
Result<HostPort> ParseHostPort(std::string_view text, unsigned min_port = 1);

}  // namespace sonomap
