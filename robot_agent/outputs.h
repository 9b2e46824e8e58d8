#pragma once
// What the agent's commands write for people and tools: the DoA CSV rows and
// azimuth-time plot of `doa`, and the CSV lines of `frames --csv`.

#include <cstdio>
#include <string>
#include <vector>

#include "common/status.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "robot_agent/doa/doa_pipeline.h"
#include "robot_agent/seams/frame_sink.h"

namespace sonomap::agent {

// dB of a scan's value: dB SPL (re 20 uPa) for calibrated SRP, dB of the
// dimensionless value otherwise.
double ScanDb(bool calibrated, double power);

// `doa --out`: the header and one row per scan. Columns: t_s (the scan's
// centre, seconds from the start of the recording), peaks_deg and peaks_db
// (';'-separated, strongest first), then one column per steering azimuth,
// named for it, e.g. `db_az_90.0`: the scan's value in dB (dB SPL re 20 uPa
// for calibrated SRP, else dB of the dimensionless value) at that azimuth
// in degrees, robot frame (0 = ahead, counter-clockwise positive).
void WriteDoaCsvHeader(FILE* csv, const doa::PipelineScan& first_scan);
void WriteDoaCsvRow(FILE* csv, const doa::PipelineScan& scan, double fs);

// `doa --plot`: an azimuth-time image of fixed size whatever the length:
// time is binned (the maximum of the scans in a bin per azimuth, which keeps
// short events), one dB scale for the whole plot with a colour bar, labelled
// axes, and the true bearings of the sources overlaid when known. Memory is
// fixed (kRows x kColumns) whatever the length of the recording.
class DoaPlot {
 public:
  static constexpr int kRows = 540, kColumns = 720;
  DoaPlot(std::string title, double duration_s, bool calibrated);
  // `t_s`: seconds from the start; `truth_bearings`: robot-frame radians.
  void Add(double t_s, const doa::PipelineScan& scan, const std::vector<double>& truth_bearings);
  Status Write(const std::string& path) const;

 private:
  std::string title_;
  double duration_s_;
  bool calibrated_;
  std::vector<float> db_;         // kRows x kColumns, -inf = no scan
  std::vector<std::vector<double>> truth_;  // per row
};

// `frames --csv`: the header, and one line per frame and audio scan (t in
// seconds since start_unix_ns).
const char* FramesCsvHeader();
void PrintFramesCsv(FILE* out, const v1::Frame& frame, int64_t start_unix_ns);

// `ros --csv-out`: those lines for each frame as it is made, t in seconds
// since the Unix epoch, flushed at once: what the ROS node publishes
// (ros/sonomap_ros). Owns `out`.
class FramesCsvSink : public seams::FrameSink {
 public:
  explicit FramesCsvSink(FILE* out);
  ~FramesCsvSink() override;
  Status Write(const sensor::Frame& frame) override;
  Status Finish(uint64_t last_seq) override;

 private:
  FILE* out_;
};

}  // namespace sonomap::agent
