// Fuzz target: what an agent sends, as the server decodes and checks it: an
// AgentMessage parsed, a Hello validated, a Frame validated against a
// session's shape and converted to the native type. Nothing may crash,
// hang or read out of bounds, whatever the bytes.
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>

#include "proto/sonomap/v1/agent.pb.h"
#include "sensor/frame.h"
#include "wire/validation.h"
#include "tests/builders.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const auto shape = *sonomap::sensor::ValidateHello(sonomap::testing::TestHello());
  sonomap::v1::AgentMessage message;
  if (!message.ParseFromArray(data, static_cast<int>(size))) return 0;
  if (message.has_hello()) (void)sonomap::sensor::ValidateHello(message.hello());
  if (message.has_frame()) {
    if (sonomap::sensor::ValidateFrame(message.frame(), shape, std::numeric_limits<int64_t>::min()).ok())
      (void)sonomap::sensor::FromProto(message.frame());
  }
  return 0;
}
