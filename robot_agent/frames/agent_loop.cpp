#include "robot_agent/frames/agent_loop.h"

#include <chrono>
#include <thread>

namespace sonomap::frames {

Result<AgentLoopSummary> RunAgentLoop(seams::SensorSource& source, FrameBuilder& builder,
                                      const std::vector<seams::FrameSink*>& sinks, const AgentLoopOptions& options) {
  const auto& setup = source.setup();
  const auto wall_start = std::chrono::steady_clock::now();
  AgentLoopSummary summary;
  seams::SensorChunk chunk;
  std::vector<sensor::Frame> frames;
  const auto write = [&]() -> Status {
    for (const auto& f : frames) {
      ++summary.frames;
      summary.last_seq = f.seq;
      for (seams::FrameSink* sink : sinks) SONOMAP_RETURN_IF_ERROR(sink->Write(f));
    }
    frames.clear();
    return OkStatus();
  };
  while (true) {
    auto more = source.Next(chunk);
    if (!more.ok()) return more.status();
    if (!*more) break;
    if (options.realtime)
      std::this_thread::sleep_until(wall_start + std::chrono::nanoseconds((chunk.start - setup.start_time).count()));
    builder.Push(chunk, frames);
    SONOMAP_RETURN_IF_ERROR(write());
    summary.sensor_s = ToSeconds(chunk.start - setup.start_time) +
                       static_cast<double>(chunk.samples) / setup.array.sample_rate_hz;
    if (options.progress) options.progress(summary.sensor_s);
  }
  builder.Finish(frames);
  SONOMAP_RETURN_IF_ERROR(write());
  for (seams::FrameSink* sink : sinks) SONOMAP_RETURN_IF_ERROR(sink->Finish(summary.last_seq));
  return summary;
}

}  // namespace sonomap::frames
