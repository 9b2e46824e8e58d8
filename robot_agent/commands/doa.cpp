#include "robot_agent/commands/doa.h"

#include <chrono>
#include <cmath>
#include <cstdio>

#include "common/output_file.h"
#include "robot_agent/commands/command_common.h"
#include "robot_agent/doa/doa_pipeline.h"
#include "robot_agent/io/recording.h"
#include "robot_agent/outputs.h"
#include "robot_agent/progress.h"

namespace sonomap::agent {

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
                DoaPlot::kRows, truth_sources.empty() || truth_poses.empty() ? "" : ", true bearings as red dots");
  return 0;
}

}  // namespace sonomap::agent
