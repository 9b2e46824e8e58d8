#include "wire/frame_file.h"

#include <google/protobuf/io/zero_copy_stream_impl.h>
#include <google/protobuf/util/delimited_message_util.h>

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <cstring>
#include <limits>

#include "wire/sensor_conversions.h"
#include "wire/validation.h"

namespace sonomap::wire {

Result<std::unique_ptr<FrameFileWriter>> FrameFileWriter::Create(const std::string& path) {
  std::unique_ptr<FrameFileWriter> w(new FrameFileWriter(path));
  w->out_.open(w->output_.path(), std::ios::binary | std::ios::trunc);
  if (!w->out_) return Status::Error(path + ": cannot write");
  w->out_.write(kFrameFileMagic, static_cast<std::streamsize>(std::strlen(kFrameFileMagic)));
  return w;
}

Status FrameFileWriter::Write(const v1::AgentMessage& message) {
  if (!google::protobuf::util::SerializeDelimitedToOstream(message, &out_) || !out_)
    return Status::Error(output_.target() + ": write failed");
  return OkStatus();
}

namespace {
Status SyncPath(const std::string& path, const std::string& what) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Status::Error(what + ": cannot open to sync: " + std::strerror(errno));
  const int rc = ::fsync(fd);
  const int error = errno;
  ::close(fd);
  if (rc != 0) return Status::Error(what + ": sync failed: " + std::strerror(error));
  return OkStatus();
}
}  // namespace

Status FrameFileWriter::Close(bool durable) {
  out_.close();
  if (!out_) return Status::Error(output_.target() + ": write failed");
  if (durable) SONOMAP_RETURN_IF_ERROR(SyncPath(output_.path(), output_.target()));
  SONOMAP_RETURN_IF_ERROR(output_.Commit());
  if (!durable) return OkStatus();
  const std::string folder = std::filesystem::path(output_.target()).parent_path().string();
  return SyncPath(folder.empty() ? "." : folder, output_.target() + "'s folder");
}

Result<std::unique_ptr<FrameFileReader>> FrameFileReader::Open(const std::string& path) {
  std::unique_ptr<FrameFileReader> r(new FrameFileReader());
  r->path_ = path;
  r->in_.open(path, std::ios::binary);
  if (!r->in_) return Status::Error(path + ": cannot open");
  char magic[32] = {};
  const size_t n = std::strlen(kFrameFileMagic);
  r->in_.read(magic, static_cast<std::streamsize>(n));
  // Every version this agent reads; their first lines are all n bytes long.
  static constexpr const char* kRead[] = {kFrameFileMagic, kFrameFileMagicV2, kFrameFileMagicV1};
  static_assert(std::all_of(std::begin(kRead), std::end(kRead), [](const char* m) {
    return std::char_traits<char>::length(m) == std::char_traits<char>::length(kFrameFileMagic);
  }));
  if (static_cast<size_t>(r->in_.gcount()) != n ||
      std::none_of(std::begin(kRead), std::end(kRead), [&](const char* m) { return std::memcmp(magic, m, n) == 0; })) {
    const bool newer = std::strncmp(magic, "sonomap-frames/", 15) == 0;
    return Status::Error(path + (newer ? ": a frames file of a version this agent does not read (it reads sonomap-frames/1 to /3)"
                                       : ": not a frames file (expected it to start with \"sonomap-frames/3\", \"/2\" or \"/1\")"));
  }
  r->stream_ = std::make_unique<google::protobuf::io::IstreamInputStream>(&r->in_);
  return r;
}

FrameFileReader::~FrameFileReader() = default;

Result<bool> FrameFileReader::Next(v1::AgentMessage& message) {
  message.Clear();  // the delimited parser merges into what is there
  bool clean_eof = false;
  const int64_t offset = static_cast<int64_t>(std::strlen(kFrameFileMagic)) + stream_->ByteCount();
  if (!google::protobuf::util::ParseDelimitedFromZeroCopyStream(&message, stream_.get(), &clean_eof)) {
    if (clean_eof) return false;
    return Status::Error(path_ + ": message " + std::to_string(index_) + " at byte " + std::to_string(offset) +
                         " is truncated or corrupt");
  }
  offset_ = offset;
  ++index_;
  return true;
}

Result<std::unique_ptr<FrameFileSession>> FrameFileSession::Open(const std::string& path) {
  auto reader = FrameFileReader::Open(path);
  if (!reader.ok()) return reader.status();
  std::unique_ptr<FrameFileSession> session(new FrameFileSession());
  session->reader_ = std::move(reader).value();
  session->last_time_ = std::numeric_limits<int64_t>::min();
  return session;
}

std::string FrameFileSession::At() const {
  return reader_->path() + ": message " + std::to_string(reader_->index()) + " at byte " + std::to_string(reader_->offset());
}

Result<bool> FrameFileSession::Next(v1::Frame& frame) {
  while (true) {
    auto more = reader_->Next(message_);
    if (!more.ok()) return more.status();
    if (!*more) {
      if (ended_) return false;
      return Status::Error(reader_->path() + ": no EndSession after frame " + std::to_string(last_seq_) + " (cut short?)");
    }
    if (ended_) return Status::Error(At() + ": a message after the EndSession");
    if (message_.has_hello()) {
      if (has_hello_) return Status::Error(At() + ": a second Hello");
      hello_ = message_.hello();
      has_hello_ = true;
      v1::Hello named = hello_;
      if (named.site().empty()) named.set_site("file");
      if (named.robot_id().empty()) named.set_robot_id("file");
      auto checked = sensor::ValidateHello(named);
      if (!checked.ok()) return Status::Error(At() + ": " + checked.message());
      shape_ = std::move(checked).value();
      continue;
    }
    if (!has_hello_) return Status::Error(At() + ": expected the Hello first");
    if (message_.has_end_session()) {
      ended_ = true;
      if (message_.end_session().last_seq() != last_seq_)
        return Status::Error(At() + ": the EndSession says last_seq " + std::to_string(message_.end_session().last_seq()) +
                             " after frame " + std::to_string(last_seq_));
      continue;  // what follows must be the end of the file
    }
    if (!message_.has_frame()) return Status::Error(At() + ": neither a Hello, a Frame nor an EndSession");
    const v1::Frame& f = message_.frame();
    if (f.seq() != last_seq_ + 1)
      return Status::Error(At() + ": frame seq " + std::to_string(f.seq()) + " after " + std::to_string(last_seq_));
    if (const Status s = sensor::ValidateFrame(f, shape_, last_time_); !s.ok()) return Status::Error(At() + ": " + s.message());
    last_time_ = f.time_unix_ns();
    last_seq_ = f.seq();
    frame = f;
    return true;
  }
}

}  // namespace sonomap::wire
