#pragma once
// SHA-256 (FIPS 180-4), for content hashes such as a site's prior map.
// Not for passwords or keys.

#include <cstdint>
#include <string>
#include <string_view>

namespace sonomap {

// Lower-case hex digest of `data`.
std::string Sha256Hex(std::string_view data);

// The same over data given in parts (a file read in blocks).
class Sha256 {
 public:
  void Update(std::string_view data);
  std::string FinalHex();  // once; the object is spent after it

 private:
  uint32_t h_[8] = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
  uint8_t block_[64] = {};
  size_t held_ = 0;      // bytes in block_
  uint64_t total_ = 0;   // bytes given
};

}  // namespace sonomap
