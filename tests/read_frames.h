#pragma once
// Every message of a frames file (sonomap-frames/3, /2 or /1), for tests that compare
// two: the Hello, the Frames and the EndSession, in order. A read error is a
// test failure, and the messages before it are returned.

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "wire/frame_file.h"

namespace sonomap::testing {

inline std::vector<v1::AgentMessage> ReadFrames(const std::string& path) {
  std::vector<v1::AgentMessage> out;
  auto reader = wire::FrameFileReader::Open(path);
  EXPECT_TRUE(reader.ok()) << reader.message();
  if (!reader.ok()) return out;
  v1::AgentMessage m;
  while (true) {
    auto more = (*reader)->Next(m);
    EXPECT_TRUE(more.ok()) << more.message();
    if (!more.ok() || !*more) break;
    out.push_back(m);
  }
  return out;
}

}  // namespace sonomap::testing
