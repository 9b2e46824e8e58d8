#pragma once
// The frames file: the agent's output when it is not streaming to a server,
// the store-and-forward format, and the server's archive of a session whose
// frames outlived the retention (server/README.md, "Retention"). The line
// "sonomap-frames/3\n", then length-delimited sonomap.v1.AgentMessage
// protobufs, exactly the messages of the /ws/agent protocol: one Hello, the
// Frames in seq order, an EndSession. The whole file may be one zstd stream
// of that (a name ending in ".zst" writes one; readers know it by its first
// bytes): one frame's levels resemble the next one's, which a stream
// compressor sees and a frame compressed alone cannot.
// Version 2 (2026-12-24) holds the frames' scans and sweeps in their compact
// form (sensors.proto), which agents before it cannot read; version 3
// (2026-12-25) the scans' levels as the changes of their steps, which
// agents before it cannot read. Files of versions 1 (floats) and 2 are read
// as before.

#include <fstream>
#include <memory>
#include <string>

#include "common/output_file.h"
#include "common/status.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "sensor/session_shape.h"

namespace google::protobuf::io {
class IstreamInputStream;
}

namespace sonomap::wire {

inline constexpr const char* kFrameFileMagic = "sonomap-frames/3\n";
// Older versions, still read.
inline constexpr const char* kFrameFileMagicV2 = "sonomap-frames/2\n";
inline constexpr const char* kFrameFileMagicV1 = "sonomap-frames/1\n";

// Writes under a partial name; Close renames the file into place, so an
// interrupted run never leaves a frames file that looks whole. A path that
// ends in ".zst" is written as one zstd stream, at level 9: 4 % smaller
// than level 3 on room-1src's frames, at 0.3 ms a frame (2.2 KB a frame,
// against 3.5 KB uncompressed and 2.8 KB in the database).
class FrameFileWriter {
 public:
  static Result<std::unique_ptr<FrameFileWriter>> Create(const std::string& path);
  ~FrameFileWriter();
  Status Write(const v1::AgentMessage& message);
  // With `durable`, the file and then its folder are synced (fsync) around
  // the rename, so that once Close returns the file survives a power loss:
  // what an archive needs before the rows it replaces are deleted.
  Status Close(bool durable = false);

 private:
  explicit FrameFileWriter(const std::string& path);
  class Compressor;
  PendingOutput output_;  // target(): the file's name, for messages
  std::ofstream out_;
  std::unique_ptr<Compressor> compressor_;  // a .zst file's
  std::unique_ptr<std::ostream> compressed_;
  std::ostream* sink_ = &out_;
};

class FrameFileReader {
 public:
  static Result<std::unique_ptr<FrameFileReader>> Open(const std::string& path);
  ~FrameFileReader();
  // The next message; false at the clean end of the file. A truncated or
  // corrupt message is an error naming the message's index and its byte
  // offset in the file (in a compressed file: in its decompressed stream).
  Result<bool> Next(v1::AgentMessage& message);
  // Of the message Next returned last: its index (0 = the Hello) and the
  // byte offset of its length prefix.
  size_t index() const { return index_ - 1; }
  int64_t offset() const { return offset_; }
  const std::string& path() const { return path_; }

 private:
  FrameFileReader();
  class Decompressor;
  std::string path_;
  std::ifstream in_;
  std::unique_ptr<Decompressor> decompressor_;  // a compressed file's
  std::unique_ptr<std::istream> decompressed_;
  std::istream* source_ = &in_;
  std::unique_ptr<google::protobuf::io::IstreamInputStream> stream_;
  size_t index_ = 0;
  int64_t offset_ = 0;
};

// A frames file read as the server takes a session: the Hello first, checked
// (wire/validation.h; a file has no site or robot yet, so empty ones read as
// "file"), then the frames in seq order, each checked against the session,
// then the EndSession with the last seq. Every damage is an error that names
// the message's index and byte offset; the frames before it were good.
class FrameFileSession {
 public:
  static Result<std::unique_ptr<FrameFileSession>> Open(const std::string& path);
  // The Hello and the session's shape: known after the first Next, or once
  // has_hello().
  bool has_hello() const { return has_hello_; }
  const v1::Hello& hello() const { return hello_; }
  const sensor::SessionShape& shape() const { return shape_; }
  // The next frame, checked: true with it; false after the EndSession. A
  // message out of order, a bad frame or a file that ends before its
  // EndSession is an error.
  Result<bool> Next(v1::Frame& frame);
  uint64_t last_seq() const { return last_seq_; }

 private:
  FrameFileSession() = default;
  std::string At() const;
  std::unique_ptr<FrameFileReader> reader_;
  v1::AgentMessage message_;
  v1::Hello hello_;
  sensor::SessionShape shape_;
  bool has_hello_ = false, ended_ = false;
  uint64_t last_seq_ = 0;
  int64_t last_time_ = 0;
};

}  // namespace sonomap::wire
