#pragma once
// The agent's frames file as a frame sink (seams/frame_sink.h): the Hello
// first, then every frame, and the EndSession on Finish. The file's format,
// its writer and its readers are the wire's (wire/frame_file.h), which the
// server's archive shares.

#include <memory>
#include <string>

#include "proto/sonomap/v1/agent.pb.h"
#include "robot_agent/seams/frame_sink.h"
#include "wire/frame_file.h"

namespace sonomap::io {

class FrameFileSink : public seams::FrameSink {
 public:
  static Result<std::unique_ptr<FrameFileSink>> Create(const std::string& path, const v1::Hello& hello);
  Status Write(const sensor::Frame& frame) override;
  Status Finish(uint64_t last_seq) override;

 private:
  std::unique_ptr<wire::FrameFileWriter> writer_;
};

}  // namespace sonomap::io
