// Fuzz target: a ROS 1 bag as `sonomap-agent import` reads it
// (robot_agent/bag/bag_file.h, ros_message.h): the input is written to a
// file, opened (header, index, connections), and every chunk is read and
// every message decoded with its connection's definition. Errors are
// expected; a crash, a hang or an out-of-bounds read is not.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>

#include "robot_agent/bag/bag_file.h"
#include "robot_agent/bag/ros_message.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path =
      (std::filesystem::temp_directory_path() / ("sonomap-fuzz-bag-" + std::to_string(getpid()) + ".bag")).string();
  if (FILE* f = std::fopen(path.c_str(), "wb")) {
    std::fwrite(data, 1, size, f);
    std::fclose(f);
  } else {
    return 0;
  }
  auto bag = sonomap::bag::BagFile::Open(path);
  if (!bag.ok()) return 0;
  std::map<uint32_t, std::optional<sonomap::bag::MessageSchema>> schemas;
  for (const auto& c : (*bag)->connections()) {
    auto schema = sonomap::bag::MessageSchema::Parse(c.type, c.definition);
    schemas[c.id] = schema.ok() ? std::optional(std::move(schema).value()) : std::nullopt;
  }
  (void)(*bag)->ForEach([&](const sonomap::bag::BagMessage& m) {
    if (const auto& schema = schemas[m.connection->id]) (void)schema->Decode(m.data);
    return sonomap::OkStatus();
  });
  return 0;
}
