// Fuzz target: a frames file read as the server takes a session
// (wire/frame_file.h, FrameFileSession: what `sonomap-agent
// frames` and `sources` read). Each input is written as a file and read to
// its end or its first error. Errors are expected; a crash, a hang or an
// out-of-bounds read is not.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "wire/frame_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path =
      (std::filesystem::temp_directory_path() / ("sonomap-fuzz-frames-" + std::to_string(getpid()) + ".frames")).string();
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  auto session = sonomap::wire::FrameFileSession::Open(path);
  if (!session.ok()) return 0;
  sonomap::v1::Frame frame;
  for (int n = 0; n < 100000; ++n) {
    auto more = (*session)->Next(frame);
    if (!more.ok() || !*more) break;
  }
  return 0;
}
