#pragma once
// A ROS 1 bag (format 2.0, wiki.ros.org/Bags/Format/2.0) read without ROS:
// its connections (topic, type and the type's full definition) from the
// index at the end, then its messages chunk by chunk, in the order they were
// recorded. Chunks may be stored plain, bz2 or lz4 (rosbag record --bz2,
// --lz4).
//
// The whole bag is checked on the way: an unindexed bag (rosbag record that
// did not end cleanly) or one cut short is refused at Open with one line that
// says how to repair it (rosbag reindex); a chunk whose messages do not match
// its index entry, or a record that runs past its chunk, fails ForEach with
// the chunk's byte offset. Every length read from the file is checked against
// what holds it before anything is allocated.

#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"

namespace sonomap::bag {

struct BagConnection {
  uint32_t id = 0;
  std::string topic, type, md5sum, definition;  // definition: the type's full text
  uint64_t messages = 0;                        // from the index
};

// A record's header as bags lay it out (and the ROS stream, ros_stream.h):
// name=value fields, the values binary, little-endian.
struct RecordHeader {
  std::vector<std::pair<std::string_view, std::string_view>> fields;  // views into the parsed bytes
  std::optional<std::string_view> Get(std::string_view name) const;
  std::optional<uint64_t> Number(std::string_view name, size_t bytes) const;  // a field of exactly `bytes`
  std::optional<int64_t> TimeNs(std::string_view name) const;                 // secs, nsecs: ns since the epoch
};
// False when a field's length runs past the bytes or a field has no '='.
bool ParseRecordHeader(std::span<const uint8_t> bytes, RecordHeader& out);
// A connection record's data (topic, type, md5sum, message_definition);
// false when topic, type or the definition is missing.
bool ParseConnection(uint32_t id, std::span<const uint8_t> data, struct BagConnection& out);

struct BagMessage {
  const BagConnection* connection = nullptr;
  int64_t receipt_ns = 0;  // when rosbag received it (the record's time), ns since the Unix epoch
  std::span<const uint8_t> data;  // the serialised message; valid during the visit only
};

class BagFile {
 public:
  static Result<std::unique_ptr<BagFile>> Open(const std::string& path);
  ~BagFile();

  const std::string& path() const { return path_; }
  const std::vector<BagConnection>& connections() const { return connections_; }
  uint64_t bytes() const { return file_bytes_; }

  // Visits every message in recorded order. A visit's error stops the walk
  // and is returned as it is; the bag's own errors name the byte offset.
  // `progress`, when given, is called with the bytes read so far.
  Status ForEach(const std::function<Status(const BagMessage&)>& visit,
                 const std::function<void(uint64_t)>& progress = {});

 private:
  struct ChunkInfo {
    uint64_t position = 0;
    std::vector<std::pair<uint32_t, uint32_t>> counts;  // (connection, messages)
  };
  BagFile() = default;
  std::string path_;
  FILE* file_ = nullptr;
  uint64_t file_bytes_ = 0;
  std::vector<BagConnection> connections_;
  std::vector<ChunkInfo> chunks_;
};

}  // namespace sonomap::bag
