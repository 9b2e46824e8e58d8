#include "robot_agent/io/frame_file.h"

#include <google/protobuf/io/zero_copy_stream_impl.h>
#include <google/protobuf/util/delimited_message_util.h>

#include <cstring>

#include "sensor/proto_conversions.h"

namespace sonomap::io {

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

Result<std::unique_ptr<FrameFileSink>> FrameFileSink::Create(const std::string& path, const v1::Hello& hello) {
  auto writer = FrameFileWriter::Create(path);
  if (!writer.ok()) return writer.status();
  v1::AgentMessage m;
  *m.mutable_hello() = hello;
  SONOMAP_RETURN_IF_ERROR((*writer)->Write(m));
  auto sink = std::make_unique<FrameFileSink>();
  sink->writer_ = std::move(writer).value();
  return sink;
}

Status FrameFileSink::Write(const sensor::Frame& frame) {
  v1::AgentMessage m;
  *m.mutable_frame() = sensor::ToProto(frame);
  return writer_->Write(m);
}

Status FrameFileSink::Finish(uint64_t last_seq) {
  v1::AgentMessage end;
  end.mutable_end_session()->set_last_seq(last_seq);
  SONOMAP_RETURN_IF_ERROR(writer_->Write(end));
  return writer_->Close();
}

Status FrameFileWriter::Close() {
  out_.close();
  if (!out_) return Status::Error(output_.target() + ": write failed");
  return output_.Commit();
}

Result<std::unique_ptr<FrameFileReader>> FrameFileReader::Open(const std::string& path) {
  std::unique_ptr<FrameFileReader> r(new FrameFileReader());
  r->path_ = path;
  r->in_.open(path, std::ios::binary);
  if (!r->in_) return Status::Error(path + ": cannot open");
  char magic[32] = {};
  const size_t n = std::strlen(kFrameFileMagic);
  r->in_.read(magic, static_cast<std::streamsize>(n));
  if (static_cast<size_t>(r->in_.gcount()) != n || std::memcmp(magic, kFrameFileMagic, n) != 0)
    return Status::Error(path + ": not a frames file (expected it to start with \"sonomap-frames/1\")");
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

}  // namespace sonomap::io
