#include "robot_agent/io/frame_file_sink.h"

#include "wire/sensor_conversions.h"

namespace sonomap::io {

Result<std::unique_ptr<FrameFileSink>> FrameFileSink::Create(const std::string& path, const v1::Hello& hello) {
  auto writer = wire::FrameFileWriter::Create(path);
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

}  // namespace sonomap::io
