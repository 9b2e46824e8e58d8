#include "robot_agent/commands.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>

#include "common/map_io.h"
#include "common/names.h"
#include "common/output_file.h"
#include "common/time.h"
#include "robot_agent/doa/doa_pipeline.h"
#include "robot_agent/frames/agent_loop.h"
#include "robot_agent/frames/frame_builder.h"
#include "robot_agent/commands/sources.h"
#include "robot_agent/commands/world.h"
#include "robot_agent/io/frame_file.h"
#include "robot_agent/io/recording.h"
#include "robot_agent/io/recording_source.h"
#include "robot_agent/outputs.h"
#include "robot_agent/progress.h"
#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/simulated_source.h"
#include "robot_agent/sim/world.h"
#include "robot_agent/uplink/uplink.h"
#include "wire/sensor_conversions.h"
#include "wire/validation.h"

namespace sonomap::agent {
namespace {

namespace fs = std::filesystem;

// Exit codes: 1 for a failure (bad input, I/O), 2 for bad usage (README).
int Fail(const char* command, const std::string& message) {
  std::fprintf(stderr, "sonomap-agent %s: %s\n", command, message.c_str());
  return 1;
}

int Usage(const char* command, const std::string& message) {
  std::fprintf(stderr, "sonomap-agent %s: %s\n", command, message.c_str());
  return 2;
}

struct RecordSummary {
  double simulated_s = 0, wall_s = 0, odometry_drift_m = 0;
  size_t channels = 0, sweeps = 0;
  double fs = 0;
};

// Writes any sensor source (a simulation, a live driver) into a recording directory.
Result<RecordSummary> Record(seams::SensorSource& source, const std::string& out_dir, bool replace, bool quiet) {
  const auto& setup = source.setup();
  auto writer = io::RecordingWriter::Create(out_dir, setup, replace);
  if (!writer.ok()) return writer.status();
  RecordSummary summary;
  summary.channels = setup.array.channels();
  summary.fs = setup.array.sample_rate_hz;
  Progress progress("recording " + setup.name, setup.expected_duration_s, quiet);
  seams::SensorChunk chunk;
  std::optional<Pose2> last_truth, last_odometry;
  while (true) {
    auto more = source.Next(chunk);
    if (!more.ok()) return more.status();
    if (!*more) break;
    SONOMAP_RETURN_IF_ERROR((*writer)->Write(chunk));
    summary.sweeps += chunk.sweeps.size();
    if (!chunk.ground_truth.empty()) last_truth = chunk.ground_truth.back().pose;
    if (!chunk.odometry.empty()) last_odometry = chunk.odometry.back().pose;
    summary.simulated_s = ToSeconds(chunk.start - setup.start_time) + static_cast<double>(chunk.samples) / summary.fs;
    progress.Update(summary.simulated_s);
  }
  SONOMAP_RETURN_IF_ERROR((*writer)->Close());
  progress.Finish(summary.simulated_s);
  summary.wall_s = progress.Elapsed();
  if (last_truth && last_odometry) summary.odometry_drift_m = (last_truth->translation() - last_odometry->translation()).norm();
  return summary;
}

sim::SimulatorOptions SimOptions(const CliArgs& args, Status& status) {
  sim::SimulatorOptions options;
  auto seed = args.GetInt("seed", 0, 0, std::numeric_limits<int64_t>::max());
  auto duration = args.GetDouble("duration", 0);
  if (!seed.ok()) status = seed.status();
  else if (args.Has("seed")) options.seed = static_cast<uint64_t>(*seed);
  if (!duration.ok()) status = duration.status();
  else if (args.Has("duration")) {
    // A frame is 0.1 s, and its scan needs a window of audio more: anything
    // shorter writes no frame at all.
    if (!(*duration >= 0.2))
      status = Status::Error("--duration: expected at least 0.2 s (one frame and its audio window), got " + *args.Get("duration"));
    options.duration_s = *duration;
  }
  options.force = args.Has("force");
  return options;
}

void PrintSummary(const std::string& out, const RecordSummary& s) {
  uintmax_t bytes = 0;
  std::error_code ec;  // the summary is best effort: a file that cannot be listed counts 0
  for (fs::directory_iterator it(out, ec), end; !ec && it != end; it.increment(ec))
    if (std::error_code file_ec; it->is_regular_file(file_ec))
      if (const uintmax_t size = it->file_size(file_ec); !file_ec) bytes += size;
  std::printf("wrote %s: %.1f s of audio, %zu channels at %.0f Hz, %zu laser sweeps, %.1f MB\n", out.c_str(),
              s.simulated_s, s.channels, s.fs, s.sweeps, static_cast<double>(bytes) / 1e6);
  std::printf("simulated %.1f s in %.1f s (%.1fx real time); odometry drift at the end %.3f m\n", s.simulated_s,
              s.wall_s, s.wall_s > 0 ? s.simulated_s / s.wall_s : 0.0, s.odometry_drift_m);
}

const std::vector<CliOption> kSimOptions = {
    {"seed", "N", "random seed", "the scenario's"},
    {"duration", "S", "simulated seconds, at most 3600 without --force", "until the path ends"},
    {"force", "", "allow runs over 3600 s (up to 7 days); with record, replace an existing recording", ""},
    {"quiet", "", "no progress output", ""},
};

// a, then the options of b that a does not already have (by name).
std::vector<CliOption> With(std::vector<CliOption> a, const std::vector<CliOption>& b) {
  for (const auto& option : b)
    if (std::none_of(a.begin(), a.end(), [&](const CliOption& o) { return o.name == option.name; }))
      a.push_back(option);
  return a;
}

int RunRecord(const CliArgs& args) {
  const auto scenario = args.Get("scenario");
  const auto out = args.Get("out");
  if (!scenario || !out) return Usage("record", "--scenario FILE and --out DIR are required (see --help)");
  Status status;
  const auto options = SimOptions(args, status);
  if (!status.ok()) return Fail("record", status.message());
  if (const Status s = CheckOutputPath("--out", *out, {*scenario}, args.Has("force")); !s.ok())
    return Fail("record", s.message());
  auto source = sim::OpenSimulation(*scenario, options);
  if (!source.ok()) return Fail("record", source.message());
  auto summary = Record(**source, *out, args.Has("force"), args.Has("quiet"));
  if (!summary.ok()) return Fail("record", summary.message());
  PrintSummary(*out, *summary);
  return 0;
}

int RunMap(const CliArgs& args) {
  const auto scenario_path = args.Get("scenario");
  const auto out = args.Get("out");
  if (!scenario_path || !out) return Usage("map", "--scenario FILE and --out FILE.yaml are required (see --help)");
  // The YAML, and beside it the PGM (map_server's) and the PNG (for people).
  const auto beside = [&](const char* extension) {
    return (fs::path(*out).parent_path() / (fs::path(*out).stem().string() + extension)).string();
  };
  const std::string png = beside(".png");
  for (const std::string& path : {*out, beside(".pgm"), png})
    if (const Status s = CheckOutputFile("--out", path, {*scenario_path}); !s.ok()) return Fail("map", s.message());
  if (const Status s = CheckDistinctOutputs({{"--out", *out}, {"--out (its PGM)", beside(".pgm")}, {"--out (its PNG)", png}}); !s.ok())
    return Fail("map", s.message());
  auto scenario = sim::LoadScenario(*scenario_path);
  if (!scenario.ok()) return Fail("map", scenario.message());
  const sim::World world(*scenario);
  const Status saved = SaveMap(world.prior_map(), *out);
  if (!saved.ok()) return Fail("map", saved.message());
  std::vector<Eigen::Vector2d> planned = {scenario->robot.start.translation()};
  planned.insert(planned.end(), scenario->robot.path.begin(), scenario->robot.path.end());
  std::vector<MapMarker> sources;
  for (const auto& s : scenario->sources) sources.push_back({s.id, s.position});
  if (const Status s = SaveMapPng(world.prior_map(), png, planned, sources); !s.ok()) return Fail("map", s.message());
  const auto& grid = world.prior_map();
  size_t counts[3] = {};
  for (Cell c : grid.cells()) ++counts[c == Cell::kFree ? 0 : c == Cell::kOccupied ? 1 : 2];
  std::printf("wrote %s: %d x %d cells at %.3f m, %zu free, %zu occupied, %zu unknown\n", out->c_str(), grid.width(),
              grid.height(), grid.resolution(), counts[0], counts[1], counts[2]);
  std::printf("wrote %s: the map with the planned path and the sources\n", png.c_str());
  return 0;
}

int RunInspect(const CliArgs& args) {
  const auto dir = args.Get("recording");
  if (!dir) return Usage("inspect", "--recording DIR is required (see --help)");
  auto reader = io::RecordingReader::Open(*dir);
  if (!reader.ok()) return Fail("inspect", reader.message());
  auto& r = **reader;
  const auto& setup = r.setup();
  // The audio in full: every sample finite, and as many frames as the header says.
  const size_t q = r.channels();
  const double fs = setup.array.sample_rate_hz;
  std::vector<float> chunk(4096 * q);
  int64_t frames = 0;
  float peak = 0;
  Progress progress("inspect audio", r.duration_s(), args.Has("quiet"));
  while (true) {
    auto read = r.ReadAudio(chunk.data(), 4096);
    if (!read.ok()) return Fail("inspect", *dir + ": " + read.message());
    const size_t got = *read;
    if (got == 0) break;
    for (size_t i = 0; i < got * q; ++i) {
      const float v = chunk[i];
      if (!std::isfinite(v)) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "%s: audio.wav: sample %lld (t = %.6f s), channel %zu is %s", dir->c_str(),
                      static_cast<long long>(frames) + static_cast<long long>(i / q),
                      static_cast<double>(frames + static_cast<int64_t>(i / q)) / fs, i % q, std::isnan(v) ? "NaN" : "infinite");
        return Fail("inspect", buf);
      }
      peak = std::max(peak, std::abs(v));
    }
    frames += static_cast<int64_t>(got);
    progress.Update(static_cast<double>(frames) / fs);
  }
  progress.Finish(static_cast<double>(frames) / fs);
  if (frames != r.audio_frames())
    return Fail("inspect", *dir + ": audio.wav: the header declares " + std::to_string(r.audio_frames()) +
                               " frames, " + std::to_string(frames) + " could be read");
  // At least one scan must fit, or every frame would be empty.
  const auto& p = setup.processing;
  const int64_t scan_samples = p.WindowSamples(fs) + static_cast<int64_t>(p.frames_per_scan - 1) * p.HopSamples(fs);
  if (scan_samples > frames) {
    char buf[200];
    std::snprintf(buf, sizeof buf, "%s: meta.json: processing: one scan needs %.3f s of audio (window_s, hop_s, "
                  "frames_per_scan %d), the recording has %.3f s", dir->c_str(), static_cast<double>(scan_samples) / fs,
                  p.frames_per_scan, static_cast<double>(frames) / fs);
    return Fail("inspect", buf);
  }
  std::printf("%s: valid recording of \"%s\"\n", dir->c_str(), setup.name.c_str());
  std::printf("  audio: %zu channels at %.0f Hz, %.2f s, all samples finite, peak %.3g Pa (%.1f dB SPL)\n", r.channels(),
              fs, r.duration_s(), static_cast<double>(peak), 20 * std::log10(std::max(static_cast<double>(peak), 1e-12) / 20e-6));
  std::printf("  odometry: %zu poses; ground truth: %zu poses\n", r.odometry().size(), r.ground_truth().size());
  for (size_t l = 0; l < setup.lasers.size(); ++l)
    std::printf("  laser %s: %zu sweeps of %d rays\n", setup.lasers[l].name.c_str(), r.laser_scan_count(l),
                setup.lasers[l].rays);
  std::printf("  map: %d x %d cells at %.3f m\n", setup.map.width(), setup.map.height(), setup.map.resolution());
  std::printf("  processing: %s, %d azimuths, band %.0f-%.0f Hz, %.0f ms per scan\n",
              sensor::MethodNames(p.methods).c_str(), p.azimuths, p.band_min_hz, p.band_max_hz,
              1e3 * static_cast<double>(scan_samples) / fs);
  if (!setup.truth_sources.empty())
    std::printf("  truth: the positions of %zu source%s\n", setup.truth_sources.size(), setup.truth_sources.size() == 1 ? "" : "s");
  return 0;
}

// The command line's --methods (or --method), --azimuths and --sources
// over `options`, validated against the array.
Status ApplyProcessingFlags(const CliArgs& args, const sensor::ArrayGeometry& array, sensor::ProcessingOptions& options) {
  if (const auto list = args.Get("methods")) {
    auto methods = sensor::ParseMethods(*list);
    if (!methods.ok()) return Status::Error("--methods: " + methods.message());
    options.methods = *methods;
  }
  if (const auto m = args.Get("method")) {
    auto method = sensor::ParseMethod(*m);
    if (!method.ok()) return Status::Error("--method: " + method.message());
    options.methods = {*method};
  }
  auto azimuths = args.GetInt("azimuths", options.azimuths, 4, sensor::kMaxAzimuths);
  if (!azimuths.ok()) return azimuths.status();
  auto sources = args.GetInt("sources", options.music_sources, 0, static_cast<long long>(array.channels()) - 1);
  if (!sources.ok()) return sources.status();
  options.azimuths = static_cast<int>(*azimuths);
  options.music_sources = static_cast<int>(*sources);
  return options.Validate(array);
}

int RunDoa(const CliArgs& args) {
  const auto dir = args.Get("recording");
  if (!dir) return Usage("doa", "--recording DIR is required (see --help)");
  auto reader = io::RecordingReader::Open(*dir);
  if (!reader.ok()) return Fail("doa", reader.message());
  const auto& setup = (*reader)->setup();
  doa::DoaOptions options{setup.processing.methods.front(), setup.processing, setup.array};
  if (const Status s = ApplyProcessingFlags(args, setup.array, options.processing); !s.ok()) return Fail("doa", s.message());
  options.method = options.processing.methods.front();
  // Offline: scans in batches of 10 (one steering-table pass per second of audio).
  auto pipeline = doa::DoaPipeline::Create(options, 10);
  if (!pipeline.ok()) return Fail("doa", pipeline.message());

  for (const char* flag : {"out", "plot"})
    if (const auto path = args.Get(flag))
      if (const Status s = CheckOutputFile(std::string("--") + flag, *path, {*dir}, flag == std::string("plot") ? ".png" : "");
          !s.ok())
        return Fail("doa", s.message());
  if (const Status s = CheckDistinctOutputs({{"--out", args.GetOr("out", "")}, {"--plot", args.GetOr("plot", "")}}); !s.ok())
    return Fail("doa", s.message());
  FILE* csv = nullptr;
  std::optional<PendingOutput> csv_output;
  if (const auto out = args.Get("out")) {
    csv_output.emplace(*out);
    csv = std::fopen(csv_output->path().c_str(), "w");
    if (!csv) return Fail("doa", "--out: cannot write " + *out);
  }
  const double fs = options.array.sample_rate_hz;
  const size_t q = options.array.channels();
  const auto& truth_poses = (*reader)->ground_truth();
  const auto& truth_sources = setup.truth_sources;
  std::optional<DoaPlot> plot;
  if (args.Has("plot"))
    plot.emplace("DoA " + std::string(sensor::MethodName(options.method)) + ": " + setup.name + " (" +
                     std::to_string(options.processing.azimuths) + " azimuths)",
                 (*reader)->duration_s(), options.method == sensor::DoaMethod::kSrp);
  // Robot-frame bearings of the true sources at time t, from the nearest true pose.
  const auto bearings_at = [&](double t_s) {
    std::vector<double> out;
    if (truth_poses.empty() || truth_sources.empty()) return out;
    const Time t = setup.start_time + FromSeconds(t_s);
    auto it = std::lower_bound(truth_poses.begin(), truth_poses.end(), t,
                               [](const sensor::TimedPose& p, Time v) { return p.time < v; });
    if (it == truth_poses.end()) --it;
    const Pose2& pose = it->pose;
    for (const auto& src : truth_sources)
      out.push_back(WrapAngle(std::atan2(src.position.y() - pose.y, src.position.x() - pose.x) - pose.theta));
    return out;
  };
  std::vector<float> chunk(4096 * q);
  std::vector<doa::PipelineScan> scans;
  size_t total_scans = 0;
  double cpu_s = 0;
  Progress progress("doa " + std::string(sensor::MethodName(options.method)), (*reader)->duration_s(), args.Has("quiet"));
  const auto emit = [&] {
    for (const auto& scan : scans) {
      if (csv) {
        if (total_scans == 0) WriteDoaCsvHeader(csv, scan);
        WriteDoaCsvRow(csv, scan, fs);
      }
      const double t_s = scan.centre_sample() / fs;
      if (plot) plot->Add(t_s, scan, bearings_at(t_s));
      ++total_scans;
    }
    scans.clear();
  };
  double done_s = 0;
  while (true) {
    auto read = (*reader)->ReadAudio(chunk.data(), 4096);
    if (!read.ok()) return Fail("doa", *dir + ": " + read.message());
    const size_t got = *read;
    if (got == 0) break;
    const auto t0 = std::chrono::steady_clock::now();
    (*pipeline)->Push(chunk.data(), got, scans);
    cpu_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    emit();
    done_s += static_cast<double>(got) / fs;
    progress.Update(done_s);
  }
  const auto t0 = std::chrono::steady_clock::now();
  (*pipeline)->Flush(scans);
  cpu_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  emit();
  progress.Finish(done_s);
  if (csv && total_scans == 0) std::fprintf(csv, "t_s,peaks_deg,peaks_db\n");
  if (csv && std::fclose(csv) != 0) return Fail("doa", "--out: write failed");
  if (csv_output)
    if (const Status s = csv_output->Commit(); !s.ok()) return Fail("doa", s.message());
  if (plot) {
    PendingOutput png(*args.Get("plot"));
    if (const Status s = plot->Write(png.path()); !s.ok()) return Fail("doa", "--plot: " + *args.Get("plot") + ": " + s.message());
    if (const Status s = png.Commit(); !s.ok()) return Fail("doa", s.message());
  }
  std::printf("%zu scans (%s, %d azimuths, band %.0f-%.0f Hz) from %.1f s of audio; DoA took %.3f s: %.0fx real time\n",
              total_scans, sensor::MethodName(options.method), options.processing.azimuths, options.processing.band_min_hz,
              options.processing.band_max_hz, done_s, cpu_s, cpu_s > 0 ? done_s / cpu_s : 0.0);
  if (csv_output) std::printf("wrote %s: one row per scan, dB per azimuth (columns db_az_DEG)\n", args.Get("out")->c_str());
  if (plot)
    std::printf("wrote %s: azimuth-time plot, %d x %d bins%s\n", args.Get("plot")->c_str(), DoaPlot::kColumns,
                DoaPlot::kRows, truth_sources.empty() || truth_poses.empty() ? "" : ", true bearings in cyan");
  return 0;
}

const std::vector<CliOption> kFrameOptions = {
    {"methods", "LIST", "DoA methods, one audio scan each per frame: srp, srp_phat, music, comma-separated",
     "the scenario's or recording's, else srp,music"},
    {"azimuths", "N", "steering directions", "the scenario's or recording's"},
    {"sources", "K", "MUSIC signal-subspace size, 0 = estimate", "the scenario's or recording's"},
    {"particles", "N", "particle filter size", "500"},
    {"map", "FILE.yaml", "localise on this prior map (ROS map_server YAML, e.g. a site's from GET /api/v1/sites/SITE/export/ros)",
     "the scenario's or recording's"},
    {"out", "FILE", "write the frames to FILE (sonomap-frames/1)", "none: summary only"},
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
    {"realtime", "", "pace the frames to the sensor clock", ""},
    {"quiet", "", "no progress output", ""},
};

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
// for; the summary goes to stdout.
int BuildFrames(const char* command, seams::SensorSource& source, const CliArgs& args,
                const std::vector<std::string>& inputs) {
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
  std::unique_ptr<io::FrameFileSink> file;
  if (const auto out = args.Get("out")) {
    if (const Status s = CheckOutputFile("--out", *out, inputs); !s.ok()) return Fail(command, s.message());
    auto created = io::FrameFileSink::Create(*out, (*builder)->MakeHello());
    if (!created.ok()) return Fail(command, created.message());
    file = std::move(created).value();
    sinks.push_back(file.get());
  }
  std::unique_ptr<uplink::UplinkSink> link;
  if (!args.Get("server"))
    for (const char* flag : {"site", "robot", "spool", "give-up-after", "ca"})
      if (args.Has(flag)) return Usage(command, std::string("--") + flag + " goes with --server URL (there is no server to stream to)");
  if (const auto url = args.Get("server")) {
    auto link_options = uplink::ParseServerUrl(*url);
    if (!link_options.ok()) return Fail(command, link_options.message());
    const auto site = args.Get("site");
    const auto robot = args.Get("robot");
    if (!site || !robot) return Usage(command, "--server needs --site NAME and --robot ID");
    // The server's rule, checked here before anything is spooled (the robot
    // id also names the default spool file).
    for (const auto& [flag, value] : {std::pair{"--site", *site}, {"--robot", *robot}})
      if (!IsValidName(value)) return Fail(command, std::string(flag) + ": expected " + kNameRule + ", got \"" + value + "\"");
    link_options->spool_path = args.GetOr("spool", DefaultSpoolPath(*robot));
    // The spool is written too: never an input, a device, or the frames file.
    if (const Status s = CheckOutputPath("--spool", link_options->spool_path, inputs); !s.ok()) return Fail(command, s.message());
    if (const Status s = CheckDistinctOutputs({{"--out", args.GetOr("out", "")}, {"--spool", link_options->spool_path}}); !s.ok())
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
    v1::Hello hello = (*builder)->MakeHello();
    hello.set_site(*site);
    hello.set_robot_id(*robot);
    auto token = AgentToken(args);
    if (!token.ok()) return Fail(command, token.message());
    hello.set_token(*token);
    auto started = uplink::Uplink::Start(*link_options, hello);
    if (!started.ok()) return Fail(command, started.message());
    link = std::make_unique<uplink::UplinkSink>(std::move(started).value());
    sinks.push_back(link.get());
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
    std::printf("server: session %llu closed with %llu frames; sent %llu, acked %llu, retransmitted %llu, "
                "reconnects %llu in %.1f s\n",
                static_cast<unsigned long long>(stats.session_id), static_cast<unsigned long long>(stats.frame_count),
                static_cast<unsigned long long>(stats.sent), static_cast<unsigned long long>(stats.acked),
                static_cast<unsigned long long>(stats.retransmitted), static_cast<unsigned long long>(stats.reconnects),
                std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count());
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
              args.Get("out") ? "; wrote " : "", args.GetOr("out", "").c_str());
  std::printf("CPU: DoA %s, localisation %.2f s: %.0f frames per CPU second (%.0fx real time)\n", per_method.c_str(),
              b.localization_cpu_s(), cpu > 0 ? static_cast<double>(summary->frames) / cpu : 0.0,
              cpu > 0 ? summary->sensor_s / cpu : 0.0);
  if (b.stats().frames > 0)
    std::printf("localisation vs ground truth: RMS %.3f m / %.2f deg (max %.3f m / %.2f deg); odometry alone: RMS %.3f m (max %.3f m)\n",
                b.stats().rms_position(), RadToDeg(b.stats().rms_heading()), b.stats().max_position,
                RadToDeg(b.stats().max_heading), b.stats().rms_odometry(), b.stats().max_odometry);
  return 0;
}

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

int RunFrames(const CliArgs& args) {
  std::optional<std::string> path = args.Get("file");
  if (!path && !args.positional().empty()) path = args.positional()[0];
  if (!path) return Usage("frames", "a frames file is required: frames FILE or --file FILE (see --help)");
  auto session = io::FrameFileSession::Open(*path);
  if (!session.ok()) return Fail("frames", session.message());
  const bool csv = args.Has("csv");
  const bool allow_truncated = args.Has("allow-truncated");
  if (csv) std::printf("%s\n", FramesCsvHeader());
  v1::Frame f;
  uint64_t frames = 0;
  int64_t first_ns = 0, last_ns = 0;
  std::string methods;
  size_t lasers = 0, azimuths = 0;
  double sum_peaks = 0;
  std::string damage;  // why the file is not a whole session
  while (true) {  // every frame is checked as the server would
    auto more = (*session)->Next(f);
    if (!more.ok()) damage = more.message();
    if (!more.ok() || !*more) break;
    if (frames++ == 0) first_ns = f.time_unix_ns();
    last_ns = f.time_unix_ns();
    lasers = static_cast<size_t>(f.lasers_size());
    methods.clear();
    for (const auto& scan : f.audio_scans()) {
      const auto method = sensor::FromProto(scan.method());
      methods += (methods.empty() ? "" : ",") + std::string(method.ok() ? sensor::MethodName(*method) : "unknown");
      azimuths = static_cast<size_t>(scan.powers_size());
      sum_peaks += scan.peaks_size();
    }
    if (csv) PrintFramesCsv(f, (*session)->hello().started_at_unix_ns());
  }
  const int64_t start_ns = (*session)->hello().started_at_unix_ns();
  const std::string description = (*session)->hello().source_description();
  if (!csv && frames == 0) {
    std::printf("%s: no frames (%s)%s\n", path->c_str(), description.c_str(), damage.empty() ? "" : " (read up to the damage)");
  } else if (!csv) {
    const size_t scans_per_frame = std::max<size_t>(1, static_cast<size_t>(std::count(methods.begin(), methods.end(), ',')) + 1);
    std::printf("%s: %llu frames (%s), t = %.2f .. %.2f s, scans %s of %zu azimuths, %zu laser scans per frame, "
                "%.1f peaks per scan%s\n",
                path->c_str(), static_cast<unsigned long long>(frames), description.c_str(),
                static_cast<double>(first_ns - start_ns) * 1e-9, static_cast<double>(last_ns - start_ns) * 1e-9,
                methods.c_str(), azimuths, lasers,
                frames ? sum_peaks / static_cast<double>(frames * scans_per_frame) : 0.0,
                damage.empty() ? "" : " (read up to the damage)");
  }
  if (!damage.empty()) {
    if (!allow_truncated) return Fail("frames", damage + "; --allow-truncated reads the frames before it");
    std::fprintf(stderr, "sonomap-agent frames: warning: %s\n", damage.c_str());
  }
  return 0;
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
  std::vector<std::string> words = {"demo", "--out", frames_path};
  if (args.Has("quiet")) words.push_back("--quiet");
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  auto frame_args = CliArgs::Parse(static_cast<int>(argv.size()), argv.data(), 1, kFrameOptions);
  if (!frame_args.ok()) return Fail("demo", frame_args.message());
  const int rc = BuildFrames("demo", **source, *frame_args, {scenario});
  if (rc != 0) return rc;
  std::printf("look at them:  build/bin/sonomap-agent frames --file %s --csv | head\n", frames_path.c_str());
  std::printf("record the same run to listen to it: build/bin/sonomap-agent record --scenario %s --out rec\n",
              scenario.c_str());
  return 0;
}

}  // namespace

const std::vector<Command>& Commands() {
  static const std::vector<Command> commands = {
      {"demo", "the agent alone: the corridor scenario through the frame pipeline into a frames file", "[options]",
       With({{"scenario", "FILE", "scenario to run", "robot_agent/scenarios/corridor-3src.json"},
             {"out", "DIR", "folder for the frames file", "demo"}},
            kSimOptions),
       RunDemo},
      {"simulate", "run the agent on a simulated scenario: DoA + localisation -> frames", "--scenario FILE [options]",
       With(With({{"scenario", "FILE", "scenario file (sonomap-scenario/1)", ""}}, kSimOptions), kFrameOptions),
       RunSimulate},
      {"replay", "run the agent on a recording directory: DoA + localisation -> frames", "--recording DIR [options]",
       With({{"recording", "DIR", "recording directory", ""}}, kFrameOptions),
       RunReplay},
      {"frames", "summarise a frames file, or print one CSV line per frame and audio scan", "FILE | --file FILE [--csv]",
       {{"file", "FILE", "frames file (sonomap-frames/1)", ""},
        {"csv", "", "seq,t,x,y,theta_deg,method,peaks_deg per frame and scan", ""},
        {"allow-truncated", "", "exit 0 on a file cut short or damaged: read the frames before the damage", ""}},
       RunFrames, 1},
      {"record", "simulate a scenario and write a recording directory", "--scenario FILE --out DIR [options]",
       With({{"scenario", "FILE", "scenario file (sonomap-scenario/1)", ""},
             {"out", "DIR", "recording directory to write", ""}},
            kSimOptions),
       RunRecord},
      {"map", "export a scenario's prior occupancy grid (ROS map_server PGM+YAML)", "--scenario FILE --out FILE.yaml",
       {{"scenario", "FILE", "scenario file", ""}, {"out", "FILE.yaml", "map YAML to write (the PGM and a PNG for people go beside it)", ""}},
       RunMap},
      {"doa", "compute the direction-of-arrival scans of a recording", "--recording DIR [options]",
       {{"recording", "DIR", "recording directory", ""},
        {"method", "M", "srp, srp_phat or music", "the first of the recording's processing.methods"},
        {"azimuths", "N", "steering directions", "the recording's processing.azimuths"},
        {"sources", "K", "MUSIC signal-subspace size, 0 = estimate", "the recording's"},
        {"out", "FILE.csv", "one row per scan: t_s, peaks_deg, peaks_db, then dB at each azimuth (db_az_DEG, robot frame)",
         "none: summary only"},
        {"plot", "FILE.png", "azimuth-time plot (fixed size, one dB scale, true bearings when known)", ""},
        {"quiet", "", "no progress output", ""}},
       RunDoa},
      {"world", "draw a scenario at random from a stated distribution of sites (rooms, L-shapes, corridors, joined rooms)",
       "--seed N --out FILE.json [--class NAME]", kWorldOptions, RunWorld},
      {"sources", "map frames files offline with the server's engines: every engine's sources and map picture",
       "FILE... --out DIR [options]", kSourcesOptions, RunSources, 1000},
      {"inspect", "check a recording directory in full (every file, every sample) and summarise it", "--recording DIR",
       {{"recording", "DIR", "recording directory", ""}, {"quiet", "", "no progress output", ""}},
       RunInspect},
  };
  return commands;
}

}  // namespace sonomap::agent
