#include "common/host_port.h"

#include <charconv>

namespace sonomap {

Result<HostPort> ParseHostPort(std::string_view text, unsigned min_port) {
  const auto bad = [&] {
    return Status::Error("expected HOST:PORT with a port in [" + std::to_string(min_port) + ", 65535], got \"" +
                         std::string(text) + "\"");
  };
  const size_t colon = text.rfind(':');
  if (colon == std::string_view::npos || colon == 0) return bad();
  unsigned port = 0;
  const char* end = text.data() + text.size();
  const auto parsed = std::from_chars(text.data() + colon + 1, end, port);
  if (parsed.ec != std::errc() || parsed.ptr != end || port < min_port || port > 65535) return bad();
  std::string_view host = text.substr(0, colon);
  if (host.front() == '[') {
    if (host.size() < 3 || host.back() != ']') return bad();
    host = host.substr(1, host.size() - 2);
  }
  // A bare IPv6 address ("::1:8080") is ambiguous; brackets, a path or a
  // second scheme are not a host.
  if (host.find_first_of("[]/ ") != std::string_view::npos) return bad();
  if (text.front() != '[' && host.find(':') != std::string_view::npos) return bad();
  return HostPort{std::string(host), static_cast<uint16_t>(port)};
}

std::string HostPort::text() const {
  const bool v6 = host.find(':') != std::string::npos;
  return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

}  // namespace sonomap
