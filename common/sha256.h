#pragma once
// SHA-256 (FIPS 180-4), for content hashes such as a site's prior map.
// Not for passwords or keys.

#include <cstdint>
#include <string>
#include <string_view>

namespace sonomap {

// Lower-case hex digest of `data`.
std::string Sha256Hex(std::string_view data);

}  // namespace sonomap
