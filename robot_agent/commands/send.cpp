#include "robot_agent/commands/send.h"

#include <chrono>
#include <cstdio>
#include <thread>

#include "robot_agent/commands/agent_run.h"
#include "robot_agent/commands/command_common.h"
#include "wire/frame_file.h"

namespace sonomap::agent {

std::vector<CliOption> SendOptions() {
  std::vector<CliOption> options = kUplinkOptions;
  for (CliOption& o : options)
    if (o.name == "site" || o.name == "robot") o.default_value = "the file's Hello's";
  options.push_back({"realtime", "", "send each frame when its time comes, as the robot made them (else as fast as the link takes them)", ""});
  return options;
}

int RunSend(const CliArgs& args) {
  const char* command = "send";
  const std::vector<std::string>& files = args.positional();
  if (files.size() != 1) return Usage(command, "expected one frames file (see --help)");
  if (!args.Get("server")) return Usage(command, "--server URL is required (see --help)");
  // Read through once first: a damaged file is refused before a session is
  // opened for it (the server would keep the frames before the damage).
  uint64_t frames = 0;
  {
    auto check = wire::FrameFileSession::Open(files[0]);
    if (!check.ok()) return Fail(command, check.message());
    v1::Frame frame;
    while (true) {
      auto more = (*check)->Next(frame);
      if (!more.ok()) return Fail(command, more.message());
      if (!*more) break;
      ++frames;
    }
  }
  auto session = wire::FrameFileSession::Open(files[0]);
  if (!session.ok()) return Fail(command, session.message());
  v1::Frame frame;
  auto first = (*session)->Next(frame);  // reads the Hello too
  if (!first.ok()) return Fail(command, first.message());
  std::unique_ptr<uplink::Uplink> link;
  if (const int failed = OpenUplink(command, args, (*session)->hello(), files, "", link)) return failed;
  const auto wall_start = std::chrono::steady_clock::now();
  const bool realtime = args.Has("realtime");
  const int64_t first_ns = frame.time_unix_ns();
  for (bool more = *first; more;) {
    // The file's own clock, from its first frame: a replay at the pace the
    // robot streamed it (frames keep their recorded times).
    if (realtime && frame.time_unix_ns() > first_ns)
      std::this_thread::sleep_until(wall_start + std::chrono::nanoseconds(frame.time_unix_ns() - first_ns));
    link->Send(frame);
    if (const auto failure = link->failure()) return Fail(command, *failure);
    auto next = (*session)->Next(frame);
    if (!next.ok()) return Fail(command, next.message());
    more = *next;
  }
  auto stats = link->Finish((*session)->last_seq());
  if (!stats.ok()) return Fail(command, stats.message());
  std::printf("%s: %llu frames sent\n", files[0].c_str(), static_cast<unsigned long long>(frames));
  PrintUplinkSummary(*stats, wall_start);
  return 0;
}

}  // namespace sonomap::agent
