#include "robot_agent/commands/agent_run.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>

#include "common/map_io.h"
#include "common/names.h"
#include "common/output_file.h"
#include "common/time.h"
#include "robot_agent/bag/ros_stream.h"
#include "robot_agent/capture/alsa_device.h"
#include "robot_agent/capture/array_file.h"
#include "robot_agent/capture/live_source.h"
#include "robot_agent/commands/command_common.h"
#include "robot_agent/frames/agent_loop.h"
#include "robot_agent/frames/frame_builder.h"
#include "robot_agent/io/frame_file_sink.h"
#include "robot_agent/io/recording_source.h"
#include "robot_agent/outputs.h"
#include "robot_agent/progress.h"
#include "robot_agent/sim/simulated_source.h"
#include "robot_agent/uplink/uplink.h"

namespace sonomap::agent {

namespace fs = std::filesystem;

namespace {

// The per-user state folder: $XDG_STATE_HOME/sonomap, else ~/.local/state/sonomap.
std::string DefaultSpoolPath(const std::string& robot) {
  std::string base;
  if (const char* state = std::getenv("XDG_STATE_HOME"); state && *state) base = state;
  else if (const char* home = std::getenv("HOME"); home && *home) base = std::string(home) + "/.local/state";
  else base = ".";
  return base + "/sonomap/spool-" + robot + ".db";
}

// --token, else --token-file, else $SONOMAP_TOKEN, else none.
Result<std::string> AgentToken(const CliArgs& args) {
  if (args.Has("token") && args.Has("token-file")) return Status::Error("--token and --token-file: give one");
  if (const auto token = args.Get("token")) return *token;
  if (const auto path = args.Get("token-file")) {
    std::ifstream in(*path);
    if (!in) return Status::Error("--token-file: cannot read " + *path);
    std::string line;
    std::getline(in, line);
    const auto b = line.find_first_not_of(" \t\r"), e = line.find_last_not_of(" \t\r");
    if (b == std::string::npos) return Status::Error("--token-file: " + *path + ": the first line is empty");
    return line.substr(b, e - b + 1);
  }
  if (const char* env = std::getenv("SONOMAP_TOKEN"); env && *env) return std::string(env);
  return std::string();
}

// Runs the frame pipeline over a sensor source into the sinks the flags ask
// for; the summary goes to stdout. `frames_out`, when given, is the frames
// file instead of --out's (the demo's --out is its folder).
}  // namespace

int RefuseUplinkFlags(const char* command, const CliArgs& args) {
  for (const char* flag : {"site", "robot", "spool", "give-up-after", "ca"})
    if (args.Has(flag)) return Usage(command, std::string("--") + flag + " goes with --server URL (there is no server to stream to)");
  return 0;
}

int OpenUplink(const char* command, const CliArgs& args, v1::Hello hello, const std::vector<std::string>& inputs,
               const std::string& frames_out, std::unique_ptr<uplink::Uplink>& uplink) {
  auto link_options = uplink::ParseServerUrl(*args.Get("server"));
  if (!link_options.ok()) return Fail(command, link_options.message());
  // The flags win; without them, the Hello's own (a frames file's).
  const std::string site = args.GetOr("site", hello.site());
  const std::string robot = args.GetOr("robot", hello.robot_id());
  if (site.empty() || robot.empty()) return Usage(command, "--server needs --site NAME and --robot ID");
  // The server's rule, checked here before anything is spooled (the robot
  // id also names the default spool file).
  for (const auto& [flag, value] : {std::pair{"--site", site}, {"--robot", robot}})
    if (!IsValidName(value)) return Fail(command, std::string(flag) + ": expected " + kNameRule + ", got \"" + value + "\"");
  link_options->spool_path = args.GetOr("spool", DefaultSpoolPath(robot));
  // The spool is written too: never an input, a device, or the frames file.
  if (const Status s = CheckOutputPath("--spool", link_options->spool_path, inputs); !s.ok()) return Fail(command, s.message());
  if (const Status s = CheckDistinctOutputs({{"--out", frames_out}, {"--spool", link_options->spool_path}}); !s.ok())
    return Fail(command, s.message());
  link_options->ca_path = args.GetOr("ca", "");
  auto give_up = args.GetDouble("give-up-after", 0);
  if (!give_up.ok()) return Fail(command, give_up.message());
  if (!(*give_up >= 0 && *give_up <= 1e7))
    return Fail(command, "--give-up-after: expected seconds in [0, 1e7], got " + *args.Get("give-up-after"));
  link_options->give_up_after_s = *give_up;
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(link_options->spool_path).parent_path(), ec);
  std::printf("spool: %s\n", link_options->spool_path.c_str());
  std::fflush(stdout);
  hello.set_site(site);
  hello.set_robot_id(robot);
  hello.set_resume_session_id(0);
  auto token = AgentToken(args);
  if (!token.ok()) return Fail(command, token.message());
  hello.set_token(*token);
  auto started = uplink::Uplink::Start(*link_options, hello);
  if (!started.ok()) return Fail(command, started.message());
  uplink = std::move(started).value();
  return 0;
}

void PrintUplinkSummary(const uplink::UplinkStats& stats, std::chrono::steady_clock::time_point wall_start) {
  std::printf("server: session %llu closed with %llu frames; sent %llu, acked %llu, retransmitted %llu, "
              "reconnects %llu in %.1f s\n",
              static_cast<unsigned long long>(stats.session_id), static_cast<unsigned long long>(stats.frame_count),
              static_cast<unsigned long long>(stats.sent), static_cast<unsigned long long>(stats.acked),
              static_cast<unsigned long long>(stats.retransmitted), static_cast<unsigned long long>(stats.reconnects),
              std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count());
}

namespace {

int BuildFrames(const char* command, seams::SensorSource& source, const CliArgs& args,
                const std::vector<std::string>& inputs, std::optional<std::string> frames_out = std::nullopt,
                seams::FrameSink* extra_sink = nullptr) {
  if (!frames_out) frames_out = args.Get("out");
  // The robot localises on --map when given (a site's map, exported from
  // the server), else on the source's own prior map; it is also the map its
  // Hello sends.
  seams::SensorSetup setup = source.setup();
  if (const auto map = args.Get("map")) {
    auto loaded = LoadMap(*map);
    if (!loaded.ok()) return Fail(command, "--map: " + loaded.message());
    // A map of another world (or in another frame) leaves the robot lost
    // from its first step. A simulation or a recording carries its own
    // map, and the two must agree both ways: this world's walls are in
    // --map, and --map's walls where this world is known are this world's
    // (a site's map may hold more rooms than one session drives), within
    // two cells. A map of the same site in the same frame agrees on nearly
    // every wall, less what was moved; another world shares walls only where
    // they happen to coincide (two rooms drawn from one corner share two of
    // four sides, about half): 70% each way is the bound between them.
    if (const OccupancyGrid& own = source.setup().map; own.width() > 0) {
      const double tolerance_m = 2 * std::max(loaded->resolution(), own.resolution());
      const double walls_in_map = OccupiedAgreement(own, *loaded, tolerance_m);
      const double map_walls_here = OccupiedAgreement(*loaded, own, tolerance_m, &own);
      if (std::min(walls_in_map, map_walls_here) < 0.7) {
        char buf[200];
        std::snprintf(buf, sizeof buf,
                      "%.0f%% of its walls lie within %.2f m of --map's, and %.0f%% of --map's walls where it is known "
                      "within %.2f m of its own",
                      100 * walls_in_map, tolerance_m, 100 * map_walls_here, tolerance_m);
        return Fail(command, "--map: " + *map + " is not a map of this world (" + inputs.at(0) + "): " + buf +
                                 " (expected 70% each way, as a map of the same site in the same frame has)");
      }
    }
    setup.map = std::move(loaded).value();
  }
  frames::FrameBuilderOptions options;
  options.processing = setup.processing;
  if (const Status s = ApplyProcessingFlags(args, setup.array, *options.processing); !s.ok()) return Fail(command, s.message());
  auto particles = args.GetInt("particles", options.localization.particles, 10, 1000000);
  if (!particles.ok()) return Fail(command, particles.message());
  options.localization.particles = static_cast<int>(*particles);
  auto builder = frames::FrameBuilder::Create(setup, options);
  if (!builder.ok()) return Fail(command, builder.message());

  std::vector<seams::FrameSink*> sinks;
  if (extra_sink) sinks.push_back(extra_sink);
  std::unique_ptr<io::FrameFileSink> file;
  if (const auto& out = frames_out) {
    if (const Status s = CheckOutputFile("--out", *out, inputs); !s.ok()) return Fail(command, s.message());
    auto created = io::FrameFileSink::Create(*out, (*builder)->MakeHello());
    if (!created.ok()) return Fail(command, created.message());
    file = std::move(created).value();
    sinks.push_back(file.get());
  }
  std::unique_ptr<uplink::UplinkSink> link;
  if (args.Get("server")) {
    std::unique_ptr<uplink::Uplink> started;
    if (const int failed = OpenUplink(command, args, (*builder)->MakeHello(), inputs, frames_out.value_or(""), started)) return failed;
    link = std::make_unique<uplink::UplinkSink>(std::move(started));
    sinks.push_back(link.get());
  } else if (const int failed = RefuseUplinkFlags(command, args)) {
    return failed;
  }
  const auto wall_start = std::chrono::steady_clock::now();
  Progress progress(std::string(command) + " " + setup.name, setup.expected_duration_s, args.Has("quiet"));
  frames::AgentLoopOptions loop;
  loop.realtime = args.Has("realtime");
  loop.progress = [&](double s) { progress.Update(s); };
  auto summary = frames::RunAgentLoop(source, **builder, sinks, loop);
  if (!summary.ok()) return Fail(command, summary.message());
  progress.Finish(summary->sensor_s);
  if (link) {
    const auto& stats = link->stats();
    PrintUplinkSummary(stats, wall_start);
    // Live sensors are timed by the system clock: how long a frame took from
    // its last sample to the server's acknowledgement.
    if (auto latency = stats.capture_to_ack_s; !latency.empty() && (std::string(command) == "live" || std::string(command) == "ros")) {
      std::sort(latency.begin(), latency.end());
      auto at = [&](double q) { return 1e3 * latency[static_cast<size_t>(q * static_cast<double>(latency.size() - 1))]; };
      std::printf("capture to acknowledgement: median %.0f ms, p99 %.0f ms, max %.0f ms over %zu frames\n", at(0.5), at(0.99),
                  at(1.0), latency.size());
    }
  }
  const auto& b = **builder;
  double doa_cpu = 0;
  std::string per_method;
  for (size_t m = 0; m < b.doa_cpu_s().size(); ++m) {
    doa_cpu += b.doa_cpu_s()[m];
    char buf[64];
    std::snprintf(buf, sizeof buf, "%s%s %.2f s", per_method.empty() ? "" : ", ", sensor::MethodName(b.processing().methods[m]),
                  b.doa_cpu_s()[m]);
    per_method += buf;
  }
  const double cpu = doa_cpu + b.localization_cpu_s();
  std::printf("%llu frames from %.1f s of sensor data (%s, %d azimuths)%s%s\n",
              static_cast<unsigned long long>(summary->frames), summary->sensor_s,
              sensor::MethodNames(b.processing().methods).c_str(), b.processing().azimuths,
              frames_out ? "; wrote " : "", frames_out.value_or("").c_str());
  std::printf("CPU: DoA %s, localisation %.2f s: %.0f frames per CPU second (%.0fx real time)\n", per_method.c_str(),
              b.localization_cpu_s(), cpu > 0 ? static_cast<double>(summary->frames) / cpu : 0.0,
              cpu > 0 ? summary->sensor_s / cpu : 0.0);
  if (b.stats().frames > 0)
    std::printf("localisation vs ground truth: RMS %.3f m / %.2f deg (max %.3f m / %.2f deg); odometry alone: RMS %.3f m (max %.3f m)\n",
                b.stats().rms_position(), RadToDeg(b.stats().rms_heading()), b.stats().max_position,
                RadToDeg(b.stats().max_heading), b.stats().rms_odometry(), b.stats().max_odometry);
  return 0;
}

}  // namespace

const std::vector<CliOption> kUplinkOptions = {
    {"server", "ws://HOST:PORT", "stream the frames to sonomap-server (wss://HOST:PORT: over TLS)", ""},
    {"ca", "FILE", "with a wss:// --server: trust the server's certificate if this PEM CA bundle signed it",
     "the system's CA certificates"},
    {"site", "NAME", "with --server: the site (its prior map is sent when new)", ""},
    {"robot", "ID", "with --server: this robot's id", ""},
    {"token", "T", "with --server: this robot's token (visible in ps: prefer --token-file or SONOMAP_TOKEN)", ""},
    {"token-file", "FILE", "with --server: read the token from FILE (its first line)", "$SONOMAP_TOKEN, else none"},
    {"spool", "FILE", "with --server: the store-and-forward spool", "$XDG_STATE_HOME/sonomap/spool-ROBOT.db"},
    {"give-up-after", "S", "with --server: exit 1 after S seconds without reaching the server (frames stay spooled)",
     "0: retry for ever"},
};

const std::vector<CliOption> kFrameOptions = With(With({
    {"methods", "LIST", "DoA methods, one audio scan each per frame: srp, srp_phat, music, comma-separated",
     "the scenario's or recording's, else srp,music"},
    {"azimuths", "N", "steering directions", "the scenario's or recording's"},
    {"sources", "K", "MUSIC signal-subspace size, 0 = estimate", "the scenario's or recording's"},
    {"particles", "N", "particle filter size", "500"},
    {"map", "FILE.yaml", "localise on this prior map (ROS map_server YAML, e.g. a site's from GET /api/v1/sites/SITE/export/ros)",
     "the scenario's or recording's"},
    {"out", "FILE", "write the frames to FILE (sonomap-frames/3; a name ending in .zst: compressed with zstd)", "none: summary only"},
}, kUplinkOptions), {
    {"realtime", "", "pace the frames to the sensor clock", ""},
    {"quiet", "", "no progress output", ""},
});

int RunSimulate(const CliArgs& args) {
  const auto scenario = args.Get("scenario");
  if (!scenario) return Usage("simulate", "--scenario FILE is required (see --help)");
  Status status;
  const auto options = SimOptions(args, status);
  if (!status.ok()) return Fail("simulate", status.message());
  auto source = sim::OpenSimulation(*scenario, options);
  if (!source.ok()) return Fail("simulate", source.message());
  // A scenario may hold one microphone (a world to record); directions need two.
  if (const size_t mics = (*source)->setup().array.microphones.size(); mics < 2)
    return Fail("simulate", *scenario + ": robot.array: " + std::to_string(mics) +
                                " microphone: direction finding needs 2 to " + std::to_string(sensor::kMaxMicrophones) +
                                " (record can simulate one)");
  return BuildFrames("simulate", **source, args, {*scenario});
}

int RunReplay(const CliArgs& args) {
  const auto dir = args.Get("recording");
  if (!dir) return Usage("replay", "--recording DIR is required (see --help)");
  auto source = io::OpenRecording(*dir);
  if (!source.ok()) return Fail("replay", source.message());
  return BuildFrames("replay", **source, args, {*dir});
}

namespace {

std::atomic<bool> live_stop{false};
extern "C" void StopLive(int) { live_stop.store(true); }

// Capture of an array file's ALSA device ("alsa:DEVICE"): its channels,
// rate, channel map, full scale and DoA defaults; stopped by SIGINT and
// SIGTERM (live_stop).
capture::LiveOptions AlsaCaptureOptions(const capture::ArrayFile& array, const std::string& audio) {
  capture::LiveOptions options;
  options.device_label = audio;
  options.array = array.array;
  options.full_scale_pa = array.full_scale_pa;
  options.processing = array.processing;
  options.device_channels = array.device_channels;
  options.channel_map = array.channel_map;
  options.stop = &live_stop;
  return options;
}

// Opens that device for exactly the array file's channels and rate.
capture::CaptureOpener AlsaOpener(const capture::ArrayFile& array, const std::string& audio) {
  const int channels = array.device_channels, rate = static_cast<int>(std::lround(array.array.sample_rate_hz));
  return [device = audio.substr(5), channels, rate] { return capture::OpenAlsaCapture(device, channels, rate); };
}

}  // namespace

int RunLive(const CliArgs& args) {
  const auto audio = args.Get("audio");
  const auto array_path = args.Get("array");
  if (!audio || !array_path) return Usage("live", "--audio alsa:DEVICE and --array FILE are required (see --help)");
  // Every session carries its site's map (the frames file's and the server's rule).
  if (!args.Has("map"))
    return Usage("live", "--map FILE.yaml is required: the map the array stands in (a site's, from GET "
                         "/api/v1/sites/SITE/export/ros; or sonomap-agent map --scenario FILE)");
  if (audio->rfind("alsa:", 0) != 0 || audio->size() == 5)
    return Fail("live", "--audio: expected alsa:DEVICE (an ALSA PCM name, e.g. alsa:hw:1 or alsa:default), got \"" + *audio + "\"");
  auto array = capture::LoadArrayFile(*array_path);
  if (!array.ok()) return Fail("live", "--array: " + array.message());
  capture::LiveOptions options = AlsaCaptureOptions(*array, *audio);
  if (const auto pose = args.Get("pose")) {
    auto parsed = ParsePoseFlag("pose", *pose);
    if (!parsed.ok()) return Fail("live", parsed.message());
    options.pose = *parsed;
  }
  auto duration = args.GetDouble("duration", 0);
  if (!duration.ok()) return Fail("live", duration.message());
  if (!(*duration >= 0 && *duration <= 1e7))
    return Fail("live", "--duration: expected seconds in [0, 1e7], got " + *args.Get("duration"));
  options.duration_s = *duration;
  std::signal(SIGINT, StopLive);
  std::signal(SIGTERM, StopLive);
  const int channels = static_cast<int>(options.array.channels());
  const int rate = static_cast<int>(std::lround(options.array.sample_rate_hz));
  auto source = capture::LiveSource::Open(options, AlsaOpener(*array, *audio));
  if (!source.ok()) return Fail("live", source.message());
  std::printf("live: %s, array %s (%d microphones at %d Hz); %s\n", audio->c_str(), array->name.c_str(), channels, rate,
              *duration > 0 ? ("for " + args.Get("duration").value() + " s").c_str() : "until interrupted (Ctrl-C)");
  std::fflush(stdout);
  const int rc = BuildFrames("live", **source, args, {*array_path});
  const auto& stats = (*source)->stats();
  std::printf("capture: %llu overruns, %llu disconnects, %llu gaps (%.3f s of audio lost); clock %s\n",
              static_cast<unsigned long long>(stats.overruns), static_cast<unsigned long long>(stats.disconnects),
              static_cast<unsigned long long>(stats.gaps), stats.lost_s,
              stats.real_time ? ("drift " + std::to_string(stats.drift_ppm) + " ppm against the system clock").c_str()
                              : "not real time: samples timed by their count");
  return rc;
}

int RunRos(const CliArgs& args) {
  const auto array_path = args.Get("array");
  const auto map = args.Get("map");
  const auto start_pose = args.Get("start-pose");
  const auto scans = args.Get("scan");
  if (!array_path || !map || !start_pose || !scans)
    return Usage("ros", "--array FILE, --map FILE.yaml, --start-pose X,Y,YAW_DEG and --scan TOPIC,... are required (see --help); "
                        "the ROS node (ros/sonomap_ros) passes them");
  auto array = capture::LoadArrayFile(*array_path);
  if (!array.ok()) return Fail("ros", "--array: " + array.message());
  auto pose = ParsePoseFlag("start-pose", *start_pose);
  if (!pose.ok()) return Fail("ros", pose.message());
  auto grid = LoadMap(*map);
  if (!grid.ok()) return Fail("ros", "--map: " + grid.message());
  bag::RosStreamOptions o;
  o.name = args.GetOr("name", "ros");
  o.array_file = *array;
  o.start_pose = *pose;
  o.map = std::move(grid).value();
  o.scan_topics = SplitCommas(*scans);
  o.odom_topic = args.GetOr("odom", "");
  o.audio_topic = args.GetOr("audio", "/audio");
  // --audio alsa:DEVICE: the array on this machine's sound card, the
  // lasers and odometry from the stream.
  if (o.audio_topic.rfind("alsa:", 0) == 0) {
    if (o.audio_topic.size() == 5) return Fail("ros", "--audio: expected a topic or alsa:DEVICE, got \"alsa:\"");
    capture::LiveOptions live = AlsaCaptureOptions(*array, o.audio_topic);
    live.pose = *pose;
    live.map = o.map;
    o.open_audio = [live, open = AlsaOpener(*array, o.audio_topic)]() -> Result<std::unique_ptr<seams::SensorSource>> {
      auto source = capture::LiveSource::Open(live, open);
      if (!source.ok()) return source.status();
      return std::unique_ptr<seams::SensorSource>(std::move(source).value());
    };
  }
  o.audio_info_topic = args.GetOr("audio-info", args.Has("audio-format") ? "" : "/audio_info");
  o.audio_format = args.GetOr("audio-format", "");
  o.base_frame = args.GetOr("base-frame", "base_link");
  o.odom_frame = args.GetOr("odom-frame", "odom");
  const std::string input = args.GetOr("input", "-");
  FILE* in = input == "-" ? stdin : std::fopen(input.c_str(), "rb");
  if (!in) return Fail("ros", "--input: " + input + ": cannot open: " + std::strerror(errno));
  o.input = in;
  o.label = input == "-" ? "stdin" : input;
  // The CSV lines go to a pipe the node reads; a node that went away must
  // not end the run (the frames still go to --out and the server).
  std::signal(SIGPIPE, SIG_IGN);
  // Ctrl-C or SIGTERM ends the run as the end of the stream does.
  o.stop = &live_stop;
  std::signal(SIGINT, StopLive);
  std::signal(SIGTERM, StopLive);
  std::unique_ptr<FramesCsvSink> csv;
  if (const auto csv_out = args.Get("csv-out")) {
    FILE* f = std::fopen(csv_out->c_str(), "w");
    if (!f) return Fail("ros", "--csv-out: " + *csv_out + ": cannot open: " + std::strerror(errno));
    csv = std::make_unique<FramesCsvSink>(f);
  }
  std::printf("ros: waiting for the setup on %s (%s; audio %s)\n", o.label.c_str(), scans->c_str(), o.audio_topic.c_str());
  std::fflush(stdout);
  auto source = bag::RosStreamSource::Open(o);
  if (!source.ok()) return Fail("ros", source.message());
  std::printf("ros: %zu lasers, %zu microphones at %.0f Hz; running\n", (*source)->setup().lasers.size(),
              o.array_file.array.channels(), o.array_file.array.sample_rate_hz);
  std::fflush(stdout);
  const int rc = BuildFrames("ros", **source, args, {*array_path, *map}, std::nullopt, csv.get());
  if (const auto* audio = dynamic_cast<const capture::LiveSource*>((*source)->audio_source())) {
    const auto& stats = audio->stats();
    std::printf("capture: %llu overruns, %llu disconnects, %llu gaps (%.3f s of audio lost); clock drift %.1f ppm\n",
                static_cast<unsigned long long>(stats.overruns), static_cast<unsigned long long>(stats.disconnects),
                static_cast<unsigned long long>(stats.gaps), stats.lost_s, stats.drift_ppm);
  }
  const auto st = (*source)->stats();
  std::printf("stream: %llu messages (%llu audio, %llu sweeps, %llu poses), %llu dropped, %llu gaps (%.3f s of audio lost); "
              "clock drift %.1f ppm\n",
              static_cast<unsigned long long>(st.messages), static_cast<unsigned long long>(st.audio_messages),
              static_cast<unsigned long long>(st.sweeps), static_cast<unsigned long long>(st.odometry),
              static_cast<unsigned long long>(st.dropped), static_cast<unsigned long long>(st.gaps), st.lost_s, st.drift_ppm);
  if (in != stdin) std::fclose(in);
  return rc;
}

int RunDemo(const CliArgs& args) {
  const std::string scenario = args.GetOr("scenario", std::string(SONOMAP_SCENARIO_DIR) + "/corridor-3src.json");
  const std::string out = args.GetOr("out", "demo");
  Status status;
  const auto options = SimOptions(args, status);
  if (!status.ok()) return Fail("demo", status.message());
  // The agent alone: simulated sensors -> DoA + localisation -> a frames
  // file. `make demo` (deploy/demo.sh) runs the whole system instead.
  std::error_code ec;
  fs::create_directories(out, ec);
  const std::string frames_path = (fs::path(out) / "frames.sonomap").string();
  std::printf("demo: simulating %s; frames to %s\n", scenario.c_str(), frames_path.c_str());
  std::fflush(stdout);  // before the progress lines on stderr
  auto source = sim::OpenSimulation(scenario, options);
  if (!source.ok()) return Fail("demo", source.message());
  // The demo's own options (--quiet) and the pipeline's defaults for the rest.
  const int rc = BuildFrames("demo", **source, args, {scenario}, frames_path);
  if (rc != 0) return rc;
  std::printf("look at them:  build/bin/sonomap-agent frames --file %s --csv | head\n", frames_path.c_str());
  std::printf("record the same run to listen to it: build/bin/sonomap-agent record --scenario %s --out rec\n",
              scenario.c_str());
  return 0;
}

}  // namespace sonomap::agent
