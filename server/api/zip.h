#pragma once
// A ZIP archive of a few small files, stored without compression (method 0):
// what the ROS export needs, readable by every unzip, no dependency.

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace sonomap::api {

// (name, contents) → the archive's bytes. Names are stored as given (UTF-8);
// each file must be under 4 GiB.
std::string StoredZip(const std::vector<std::pair<std::string, std::string>>& files);
uint32_t Crc32(const std::string& bytes);

}  // namespace sonomap::api
