#include "robot_agent/commands.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/map_io.h"
#include "common/time.h"
#include "robot_agent/doa/doa_pipeline.h"
#include "robot_agent/frames/frame_builder.h"
#include "robot_agent/io/frame_file.h"
#include "robot_agent/sensors/sensor_source.h"
#include "robot_agent/uplink/uplink.h"
#include <thread>
#include "robot_agent/io/recording.h"
#include "robot_agent/progress.h"
#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/simulator.h"

namespace sonomap::agent {
namespace {

namespace fs = std::filesystem;

int Fail(const char* command, const std::string& message) {
  std::fprintf(stderr, "sonomap-agent %s: %s\n", command, message.c_str());
  return 1;
}

struct RecordSummary {
  double simulated_s = 0, wall_s = 0, odometry_drift_m = 0;
  size_t channels = 0, sweeps = 0;
  double fs = 0;
};

// Simulates `scenario_path` into a recording directory at `out_dir`.
Result<RecordSummary> Record(const std::string& scenario_path, const std::string& out_dir,
                             const sim::SimulatorOptions& options, bool quiet) {
  auto scenario = sim::LoadScenario(scenario_path);
  if (!scenario.ok()) return scenario.status();
  auto simulator = sim::Simulator::Create(std::move(scenario).value(), options);
  if (!simulator.ok()) return simulator.status();
  sim::Simulator& s = **simulator;

  io::RecordingMeta meta;
  meta.scenario = s.scenario().name;
  meta.fs = s.fs();
  meta.microphones = s.scenario().robot.array.positions;
  meta.lasers = s.scenario().robot.lasers;
  meta.start_time = UnixClock::now();
  meta.seed = s.seed();
  meta.speed_of_sound = s.scenario().acoustics.speed_of_sound;
  meta.processing = s.scenario().processing;
  meta.start_pose = s.scenario().robot.start;
  auto writer = io::RecordingWriter::Create(out_dir, meta, s.world().prior_map());
  if (!writer.ok()) return writer.status();

  RecordSummary summary;
  summary.channels = s.channels();
  summary.fs = s.fs();
  Progress progress("recording " + s.scenario().name, s.ExpectedDuration(), quiet);
  sim::SimBlock block;
  Pose2 last_truth, last_odometry;
  while (s.Next(block)) {
    SONOMAP_RETURN_IF_ERROR((*writer)->WriteAudio(block.audio.data(), block.samples));
    SONOMAP_RETURN_IF_ERROR((*writer)->WriteGroundTruth({block.truth.t_s, block.truth.pose}));
    SONOMAP_RETURN_IF_ERROR((*writer)->WriteOdometry({block.odometry.t_s, block.odometry.pose}));
    for (const auto& sweep : block.sweeps) {
      SONOMAP_RETURN_IF_ERROR((*writer)->WriteLaser(static_cast<size_t>(sweep.laser), {sweep.t_s, sweep.ranges}));
      ++summary.sweeps;
    }
    last_truth = block.truth.pose;
    last_odometry = block.odometry.pose;
    summary.simulated_s = block.t_s + static_cast<double>(block.samples) / s.fs();
    progress.Update(summary.simulated_s);
  }
  SONOMAP_RETURN_IF_ERROR((*writer)->Close());
  progress.Finish(summary.simulated_s);
  summary.wall_s = progress.Elapsed();
  summary.odometry_drift_m = (last_truth.translation() - last_odometry.translation()).norm();
  return summary;
}

sim::SimulatorOptions SimOptions(const CliArgs& args, Status& status) {
  sim::SimulatorOptions options;
  auto seed = args.GetInt("seed", -1);
  auto duration = args.GetDouble("duration", 0);
  if (!seed.ok()) status = seed.status();
  else if (*seed >= 0) options.seed = static_cast<uint64_t>(*seed);
  if (!duration.ok()) status = duration.status();
  else if (args.Has("duration")) {
    if (*duration <= 0) status = Status::Error("--duration: expected a positive number of seconds, got " + *args.Get("duration"));
    options.duration_s = *duration;
  }
  return options;
}

void PrintSummary(const std::string& out, const RecordSummary& s) {
  uintmax_t bytes = 0;
  for (const auto& e : fs::directory_iterator(out))
    if (e.is_regular_file()) bytes += e.file_size();
  std::printf("wrote %s: %.1f s of audio, %zu channels at %.0f Hz, %zu laser sweeps, %.1f MB\n", out.c_str(),
              s.simulated_s, s.channels, s.fs, s.sweeps, static_cast<double>(bytes) / 1e6);
  std::printf("simulated %.1f s in %.1f s (%.1fx real time); odometry drift at the end %.3f m\n", s.simulated_s,
              s.wall_s, s.wall_s > 0 ? s.simulated_s / s.wall_s : 0.0, s.odometry_drift_m);
}

const std::vector<CliOption> kSimOptions = {
    {"seed", "N", "random seed", "the scenario's"},
    {"duration", "S", "simulated seconds", "until the path ends"},
    {"quiet", "", "no progress output", ""},
};

std::vector<CliOption> With(std::vector<CliOption> a, const std::vector<CliOption>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

int RunRecord(const CliArgs& args) {
  const auto scenario = args.Get("scenario");
  const auto out = args.Get("out");
  if (!scenario || !out) return Fail("record", "--scenario FILE and --out DIR are required (see --help)");
  Status status;
  const auto options = SimOptions(args, status);
  if (!status.ok()) return Fail("record", status.message());
  auto summary = Record(*scenario, *out, options, args.Has("quiet"));
  if (!summary.ok()) return Fail("record", summary.message());
  PrintSummary(*out, *summary);
  return 0;
}

int RunMap(const CliArgs& args) {
  const auto scenario_path = args.Get("scenario");
  const auto out = args.Get("out");
  if (!scenario_path || !out) return Fail("map", "--scenario FILE and --out FILE.yaml are required (see --help)");
  auto scenario = sim::LoadScenario(*scenario_path);
  if (!scenario.ok()) return Fail("map", scenario.message());
  const sim::World world(*scenario);
  const Status saved = SaveMap(world.prior_map(), *out);
  if (!saved.ok()) return Fail("map", saved.message());
  const auto& grid = world.prior_map();
  size_t counts[3] = {};
  for (Cell c : grid.cells()) ++counts[c == Cell::kFree ? 0 : c == Cell::kOccupied ? 1 : 2];
  std::printf("wrote %s: %d x %d cells at %.3f m, %zu free, %zu occupied, %zu unknown\n", out->c_str(), grid.width(),
              grid.height(), grid.resolution(), counts[0], counts[1], counts[2]);
  return 0;
}

int RunInspect(const CliArgs& args) {
  const auto dir = args.Get("recording");
  if (!dir) return Fail("inspect", "--recording DIR is required (see --help)");
  auto reader = io::RecordingReader::Open(*dir);
  if (!reader.ok()) return Fail("inspect", reader.message());
  const auto& r = **reader;
  std::printf("%s: valid recording of \"%s\"\n", dir->c_str(), r.meta().scenario.c_str());
  std::printf("  audio: %zu channels at %.0f Hz, %.2f s\n", r.channels(), r.meta().fs, r.duration_s());
  std::printf("  odometry: %zu poses; ground truth: %zu poses\n", r.odometry().size(), r.ground_truth().size());
  for (size_t l = 0; l < r.meta().lasers.size(); ++l)
    std::printf("  laser %s: %zu sweeps of %d rays\n", r.meta().lasers[l].name.c_str(), r.laser_scan_count(l),
                r.meta().lasers[l].rays);
  std::printf("  map: %d x %d cells at %.3f m\n", r.map().width(), r.map().height(), r.map().resolution());
  return 0;
}

// The command line's --method, --azimuths and --sources over `options`.
Status ApplyDoaFlags(const CliArgs& args, doa::DoaOptions& options) {
  if (const auto m = args.Get("method")) {
    auto method = doa::ParseMethod(*m);
    if (!method.ok()) return Status::Error("--" + method.message());
    options.method = *method;
  }
  auto azimuths = args.GetInt("azimuths", options.azimuths);
  if (!azimuths.ok()) return azimuths.status();
  auto sources = args.GetInt("sources", options.music_sources);
  if (!sources.ok()) return sources.status();
  options.azimuths = static_cast<int>(*azimuths);
  options.music_sources = static_cast<int>(*sources);
  return options.Validate();
}

double ScanDb(const doa::AudioScan& scan, double power) {
  // SRP: dB SPL of the band's mean square; the others: dB of a dimensionless value.
  const double ref = scan.calibrated ? 20e-6 * 20e-6 : 1.0;
  return 10.0 * std::log10(std::max(power, 1e-30) / ref);
}

Status WritePlot(const std::string& path, const std::vector<std::vector<float>>& rows_db) {
  if (rows_db.empty()) return Status::Error("--plot: no scans to plot");
  const int h = static_cast<int>(rows_db.size()), w = static_cast<int>(rows_db[0].size());
  cv::Mat grey(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    const auto& row = rows_db[static_cast<size_t>(y)];
    // Each scan from its own minimum to its maximum (SRP without PHAT has a
    // high floor: the peaks stand a few dB above it).
    const auto [lo, hi] = std::minmax_element(row.begin(), row.end());
    const float span = std::max(*hi - *lo, 1e-3f);
    for (int x = 0; x < w; ++x)
      grey.at<uint8_t>(y, x) = static_cast<uint8_t>((row[static_cast<size_t>(x)] - *lo) / span * 255.0f);
  }
  cv::Mat colour, big;
  cv::applyColorMap(grey, colour, cv::COLORMAP_INFERNO);
  const int sx = std::max(1, 720 / w), sy = std::max(1, 600 / h);
  cv::resize(colour, big, cv::Size(w * sx, h * sy), 0, 0, cv::INTER_NEAREST);
  try {
    if (!cv::imwrite(path, big)) return Status::Error("--plot: cannot write " + path);
  } catch (const cv::Exception& e) {
    return Status::Error("--plot: cannot write " + path + ": " + e.what());
  }
  return OkStatus();
}

int RunDoa(const CliArgs& args) {
  const auto dir = args.Get("recording");
  if (!dir) return Fail("doa", "--recording DIR is required (see --help)");
  auto reader = io::RecordingReader::Open(*dir);
  if (!reader.ok()) return Fail("doa", reader.message());
  const auto& meta = (*reader)->meta();
  auto options = frames::DoaOptionsFrom(meta.processing, meta.fs, meta.microphones, meta.speed_of_sound);
  if (const Status s = ApplyDoaFlags(args, options); !s.ok()) return Fail("doa", s.message());
  // Offline: scans in batches of 10 (one steering-table pass per second of audio).
  auto pipeline = doa::DoaPipeline::Create(options, 10);
  if (!pipeline.ok()) return Fail("doa", pipeline.message());

  FILE* csv = nullptr;
  if (const auto out = args.Get("out")) {
    csv = std::fopen(out->c_str(), "w");
    if (!csv) return Fail("doa", "--out: cannot write " + *out);
    std::fprintf(csv, "t,peaks_deg,peaks_db");
    for (int i = 0; i < options.azimuths; ++i) std::fprintf(csv, ",p%d", i);
    std::fprintf(csv, "\n");
  }
  const double fs = options.fs;
  const size_t q = options.mics.size();
  std::vector<float> chunk(4096 * q);
  std::vector<doa::AudioScan> scans;
  std::vector<std::vector<float>> plot_rows;
  size_t total_scans = 0;
  double cpu_s = 0;
  Progress progress("doa " + std::string(doa::MethodName(options.method)), (*reader)->duration_s(), args.Has("quiet"));
  const auto emit = [&] {
    for (const auto& scan : scans) {
      std::vector<float> db(scan.powers.size());
      for (size_t i = 0; i < db.size(); ++i) db[i] = static_cast<float>(ScanDb(scan, scan.powers[i]));
      if (csv) {
        std::string peaks_deg, peaks_db;
        for (const auto& p : scan.peaks) {
          char buf[64];
          std::snprintf(buf, sizeof buf, "%s%.2f", peaks_deg.empty() ? "" : ";", RadToDeg(p.azimuth));
          peaks_deg += buf;
          std::snprintf(buf, sizeof buf, "%s%.2f", peaks_db.empty() ? "" : ";", ScanDb(scan, p.power));
          peaks_db += buf;
        }
        std::fprintf(csv, "%.4f,%s,%s", scan.centre_sample() / fs, peaks_deg.c_str(), peaks_db.c_str());
        for (float v : db) std::fprintf(csv, ",%.2f", static_cast<double>(v));
        std::fprintf(csv, "\n");
      }
      if (args.Has("plot")) plot_rows.push_back(std::move(db));
      ++total_scans;
    }
    scans.clear();
  };
  double done_s = 0;
  while (true) {
    const size_t got = (*reader)->ReadAudio(chunk.data(), 4096);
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
  if (csv && std::fclose(csv) != 0) return Fail("doa", "--out: write failed");
  if (const auto plot = args.Get("plot")) {
    const Status s = WritePlot(*plot, plot_rows);
    if (!s.ok()) return Fail("doa", s.message());
  }
  std::printf("%zu scans (%s, %d azimuths, band %.0f-%.0f Hz) from %.1f s of audio; DoA took %.3f s: %.0fx real time\n",
              total_scans, doa::MethodName(options.method), options.azimuths, options.band_min_hz,
              options.band_max_hz, done_s, cpu_s, cpu_s > 0 ? done_s / cpu_s : 0.0);
  return 0;
}

const std::vector<CliOption> kFrameOptions = {
    {"method", "M", "DoA method: srp, srp_phat or music", "the scenario's or recording's"},
    {"azimuths", "N", "steering directions", "the scenario's or recording's"},
    {"sources", "K", "MUSIC signal-subspace size, 0 = estimate", "the scenario's or recording's"},
    {"particles", "N", "particle filter size", "500"},
    {"out", "FILE", "write the frames to FILE (sonomap-frames/1)", "none: summary only"},
    {"server", "ws://HOST:PORT", "stream the frames to sonomap-server", ""},
    {"site", "NAME", "with --server: the site (its prior map is sent when new)", ""},
    {"robot", "ID", "with --server: this robot's id", ""},
    {"token", "T", "with --server: this robot's token", ""},
    {"spool", "FILE", "with --server: the store-and-forward spool", "./sonomap-spool-ROBOT.db"},
    {"realtime", "", "pace the frames to the sensor clock", ""},
    {"quiet", "", "no progress output", ""},
};

// Runs the frame pipeline over a sensor source; the summary goes to stdout.
int BuildFrames(const char* command, sensors::SensorSource& source, const CliArgs& args) {
  const auto& setup = source.setup();
  frames::FrameBuilderOptions options;
  options.doa = frames::DefaultDoaOptions(setup);
  if (const Status s = ApplyDoaFlags(args, options.doa); !s.ok()) return Fail(command, s.message());
  auto particles = args.GetInt("particles", options.localization.particles);
  if (!particles.ok()) return Fail(command, particles.message());
  options.localization.particles = static_cast<int>(*particles);
  auto builder = frames::FrameBuilder::Create(setup, options);
  if (!builder.ok()) return Fail(command, builder.message());

  std::unique_ptr<io::FrameFileWriter> writer;
  if (const auto out = args.Get("out")) {
    auto w = io::FrameFileWriter::Create(*out);
    if (!w.ok()) return Fail(command, w.message());
    writer = std::move(w).value();
    v1::AgentMessage hello;
    *hello.mutable_hello() = (*builder)->MakeHello();
    const Status s = writer->Write(hello);
    if (!s.ok()) return Fail(command, s.message());
  }
  std::unique_ptr<uplink::Uplink> link;
  if (const auto url = args.Get("server")) {
    auto options = uplink::ParseServerUrl(*url);
    if (!options.ok()) return Fail(command, options.message());
    const auto site = args.Get("site");
    const auto robot = args.Get("robot");
    if (!site || !robot) return Fail(command, "--server needs --site NAME and --robot ID");
    options->spool_path = args.GetOr("spool", "./sonomap-spool-" + *robot + ".db");
    v1::Hello hello = (*builder)->MakeHello();
    hello.set_site(*site);
    hello.set_robot_id(*robot);
    hello.set_token(args.GetOr("token", ""));
    auto started = uplink::Uplink::Start(*options, hello);
    if (!started.ok()) return Fail(command, started.message());
    link = std::move(started).value();
  }
  const bool realtime = args.Has("realtime");
  const auto wall_start = std::chrono::steady_clock::now();
  Progress progress(std::string(command) + " " + setup.name, setup.expected_duration_s, args.Has("quiet"));
  sensors::SensorChunk chunk;
  std::vector<v1::Frame> out;
  uint64_t frames = 0, last_seq = 0;
  double sensor_s = 0;
  const auto write = [&]() -> Status {
    for (auto& f : out) {
      ++frames;
      last_seq = f.seq();
      if (link) link->Send(f);
      if (writer) {
        v1::AgentMessage m;
        *m.mutable_frame() = std::move(f);
        SONOMAP_RETURN_IF_ERROR(writer->Write(m));
      }
    }
    out.clear();
    return OkStatus();
  };
  while (source.Next(chunk)) {
    if (realtime) std::this_thread::sleep_until(wall_start + std::chrono::duration<double>(chunk.t_s));
    (*builder)->Push(chunk, out);
    const Status s = write();
    if (!s.ok()) return Fail(command, s.message());
    sensor_s = chunk.t_s + static_cast<double>(chunk.samples) / setup.fs;
    progress.Update(sensor_s);
  }
  (*builder)->Finish(out);
  if (const Status s = write(); !s.ok()) return Fail(command, s.message());
  if (writer) {
    v1::AgentMessage end;
    end.mutable_end_session()->set_last_seq(last_seq);
    Status s = writer->Write(end);
    if (s.ok()) s = writer->Close();
    if (!s.ok()) return Fail(command, s.message());
  }
  progress.Finish(sensor_s);
  if (link) {
    const auto t0 = std::chrono::steady_clock::now();
    auto stats = link->Finish(last_seq);
    if (!stats.ok()) return Fail(command, stats.message());
    std::printf("server: session %llu closed with %llu frames; sent %llu, acked %llu, retransmitted %llu, "
                "reconnects %llu in %.1f s (%.1f s waiting for the last acks)\n",
                static_cast<unsigned long long>(stats->session_id), static_cast<unsigned long long>(stats->frame_count),
                static_cast<unsigned long long>(stats->sent), static_cast<unsigned long long>(stats->acked),
                static_cast<unsigned long long>(stats->retransmitted), static_cast<unsigned long long>(stats->reconnects),
                std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count(),
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  const auto& b = **builder;
  const double cpu = b.doa_cpu_s() + b.localization_cpu_s();
  std::printf("%llu frames from %.1f s of sensor data (%s, %d azimuths)%s%s\n",
              static_cast<unsigned long long>(frames), sensor_s, doa::MethodName(options.doa.method),
              options.doa.azimuths, args.Get("out") ? "; wrote " : "", args.GetOr("out", "").c_str());
  std::printf("CPU: DoA %.2f s, localisation %.2f s: %.0f frames per CPU second (%.0fx real time)\n", b.doa_cpu_s(),
              b.localization_cpu_s(), cpu > 0 ? static_cast<double>(frames) / cpu : 0.0, cpu > 0 ? sensor_s / cpu : 0.0);
  if (b.stats().frames > 0)
    std::printf("localisation vs ground truth: RMS %.3f m / %.2f deg (max %.3f m / %.2f deg); odometry alone: RMS %.3f m (max %.3f m)\n",
                b.stats().rms_position(), RadToDeg(b.stats().rms_heading()), b.stats().max_position,
                RadToDeg(b.stats().max_heading), b.stats().rms_odometry(), b.stats().max_odometry);
  return 0;
}

int RunSimulate(const CliArgs& args) {
  const auto scenario = args.Get("scenario");
  if (!scenario) return Fail("simulate", "--scenario FILE is required (see --help)");
  Status status;
  const auto options = SimOptions(args, status);
  if (!status.ok()) return Fail("simulate", status.message());
  auto source = sensors::OpenSimulation(*scenario, options);
  if (!source.ok()) return Fail("simulate", source.message());
  return BuildFrames("simulate", **source, args);
}

int RunReplay(const CliArgs& args) {
  const auto dir = args.Get("recording");
  if (!dir) return Fail("replay", "--recording DIR is required (see --help)");
  auto source = sensors::OpenRecording(*dir);
  if (!source.ok()) return Fail("replay", source.message());
  return BuildFrames("replay", **source, args);
}

int RunFrames(const CliArgs& args) {
  const auto path = args.Get("file");
  if (!path) return Fail("frames", "--file FILE is required (see --help)");
  auto reader = io::FrameFileReader::Open(*path);
  if (!reader.ok()) return Fail("frames", reader.message());
  const bool csv = args.Has("csv");
  if (csv) std::printf("seq,t,x,y,theta_deg,peaks_deg\n");
  v1::AgentMessage m;
  uint64_t frames = 0;
  int64_t first_ns = 0, last_ns = 0, start_ns = 0;
  std::string description;
  size_t lasers = 0, azimuths = 0;
  double sum_peaks = 0;
  while (true) {
    auto more = (*reader)->Next(m);
    if (!more.ok()) return Fail("frames", more.message());
    if (!*more) break;
    if (m.has_hello()) {
      start_ns = m.hello().started_at_unix_ns();
      description = m.hello().source_description();
      continue;
    }
    if (!m.has_frame()) continue;
    const auto& f = m.frame();
    if (frames++ == 0) first_ns = f.time_unix_ns();
    last_ns = f.time_unix_ns();
    lasers = static_cast<size_t>(f.lasers_size());
    azimuths = static_cast<size_t>(f.audio().powers_size());
    sum_peaks += f.audio().peaks_size();
    if (csv) {
      std::string peaks;
      for (const auto& p : f.audio().peaks()) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%s%.2f", peaks.empty() ? "" : ";", RadToDeg(p.azimuth()));
        peaks += buf;
      }
      std::printf("%llu,%.4f,%.4f,%.4f,%.3f,%s\n", static_cast<unsigned long long>(f.seq()),
                  static_cast<double>(f.time_unix_ns() - start_ns) * 1e-9, f.pose().pose().x(), f.pose().pose().y(),
                  RadToDeg(f.pose().pose().theta()), peaks.c_str());
    }
  }
  if (!csv)
    std::printf("%s: %llu frames (%s), t = %.2f .. %.2f s, %zu azimuths, %zu laser scans per frame, %.1f peaks per scan\n",
                path->c_str(), static_cast<unsigned long long>(frames), description.c_str(),
                static_cast<double>(first_ns - start_ns) * 1e-9, static_cast<double>(last_ns - start_ns) * 1e-9,
                azimuths, lasers, frames ? sum_peaks / static_cast<double>(frames) : 0.0);
  return 0;
}

int RunDemo(const CliArgs& args) {
  const std::string scenario = args.GetOr("scenario", std::string(SONOMAP_SCENARIO_DIR) + "/corridor-3src.json");
  const std::string out = args.GetOr("out", "demo");
  Status status;
  const auto options = SimOptions(args, status);
  if (!status.ok()) return Fail("demo", status.message());
  // The agent's main job as far as it exists: simulated sensors -> DoA +
  // localisation -> frames (to a file until the server takes them).
  std::error_code ec;
  fs::create_directories(out, ec);
  const std::string frames_path = (fs::path(out) / "frames.sonomap").string();
  std::printf("demo: simulating %s; frames to %s\n", scenario.c_str(), frames_path.c_str());
  std::fflush(stdout);  // before the progress lines on stderr
  auto source = sensors::OpenSimulation(scenario, options);
  if (!source.ok()) return Fail("demo", source.message());
  std::vector<std::string> words = {"demo", "--out", frames_path};
  if (args.Has("quiet")) words.push_back("--quiet");
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  auto frame_args = CliArgs::Parse(static_cast<int>(argv.size()), argv.data(), 1, kFrameOptions);
  if (!frame_args.ok()) return Fail("demo", frame_args.message());
  const int rc = BuildFrames("demo", **source, *frame_args);
  if (rc != 0) return rc;
  std::printf("look at them:  build/bin/sonomap-agent frames --file %s --csv | head\n", frames_path.c_str());
  std::printf("record the same run to listen to it: build/bin/sonomap-agent record --scenario %s --out rec\n",
              scenario.c_str());
  return 0;
}

}  // namespace

const std::vector<Command>& Commands() {
  static const std::vector<Command> commands = {
      {"demo", "simulate the corridor scenario through the whole agent into a frames file (make demo)", "[options]",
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
      {"frames", "summarise a frames file, or print one CSV line per frame", "--file FILE [--csv]",
       {{"file", "FILE", "frames file (sonomap-frames/1)", ""}, {"csv", "", "seq,t,x,y,theta_deg,peaks_deg per frame", ""}},
       RunFrames},
      {"record", "simulate a scenario and write a recording directory", "--scenario FILE --out DIR [options]",
       With({{"scenario", "FILE", "scenario file (sonomap-scenario/1)", ""},
             {"out", "DIR", "recording directory to write", ""}},
            kSimOptions),
       RunRecord},
      {"map", "export a scenario's prior occupancy grid (ROS map_server PGM+YAML)", "--scenario FILE --out FILE.yaml",
       {{"scenario", "FILE", "scenario file", ""}, {"out", "FILE.yaml", "map YAML to write (the PGM goes beside it)", ""}},
       RunMap},
      {"doa", "compute the direction-of-arrival scans of a recording", "--recording DIR [options]",
       {{"recording", "DIR", "recording directory", ""},
        {"method", "M", "srp, srp_phat or music", "the recording's processing.method"},
        {"azimuths", "N", "steering directions", "the recording's processing.azimuths"},
        {"sources", "K", "MUSIC signal-subspace size, 0 = estimate", "the recording's"},
        {"out", "FILE.csv", "one row per scan: t, peaks_deg, peaks_db, p0..p{N-1} (dB)", "none: summary only"},
        {"plot", "FILE.png", "azimuth-time spectrogram", ""},
        {"quiet", "", "no progress output", ""}},
       RunDoa},
      {"inspect", "check a recording directory and summarise it", "--recording DIR",
       {{"recording", "DIR", "recording directory", ""}},
       RunInspect},
  };
  return commands;
}

}  // namespace sonomap::agent
