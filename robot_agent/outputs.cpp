#include "robot_agent/outputs.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/pose2.h"
#include "wire/sensor_conversions.h"

namespace sonomap::agent {

double ScanDb(bool calibrated, double power) {
  const double ref = calibrated ? 20e-6 * 20e-6 : 1.0;
  return 10.0 * std::log10(std::max(power, 1e-30) / ref);
}

void WriteDoaCsvHeader(FILE* csv, const doa::PipelineScan& first_scan) {
  std::fprintf(csv, "t_s,peaks_deg,peaks_db");
  for (size_t i = 0; i < first_scan.powers.size(); ++i)
    std::fprintf(csv, ",db_az_%.1f", RadToDeg(WrapAngle(kTwoPi * static_cast<double>(i) / static_cast<double>(first_scan.powers.size()))));
  std::fprintf(csv, "\n");
}

void WriteDoaCsvRow(FILE* csv, const doa::PipelineScan& scan, double fs) {
  std::string peaks_deg, peaks_db;
  for (const auto& p : scan.peaks) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%s%.2f", peaks_deg.empty() ? "" : ";", RadToDeg(p.azimuth));
    peaks_deg += buf;
    std::snprintf(buf, sizeof buf, "%s%.2f", peaks_db.empty() ? "" : ";", ScanDb(scan.calibrated, p.power));
    peaks_db += buf;
  }
  std::fprintf(csv, "%.4f,%s,%s", scan.centre_sample() / fs, peaks_deg.c_str(), peaks_db.c_str());
  for (float v : scan.powers) std::fprintf(csv, ",%.2f", ScanDb(scan.calibrated, v));
  std::fprintf(csv, "\n");
}

namespace {
constexpr float kNoScan = -std::numeric_limits<float>::infinity();

// Pixel column of a robot-frame azimuth: 0 deg (ahead) at the left, 360 at
// the right, counterclockwise, as every angle Sonomap shows (REST, the
// viewer, the frames CSV).
int ColumnOf(double azimuth) {
  const double u = WrapAnglePositive(azimuth) / kTwoPi;
  return std::clamp(static_cast<int>(u * DoaPlot::kColumns), 0, DoaPlot::kColumns - 1);
}

double NiceStep(double span, int ticks) {
  const double raw = span / ticks;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (raw <= m * p) return m * p;
  return 10 * p;
}
}  // namespace

DoaPlot::DoaPlot(std::string title, double duration_s, bool calibrated)
    : title_(std::move(title)), duration_s_(std::max(duration_s, 1e-3)), calibrated_(calibrated),
      db_(static_cast<size_t>(kRows) * kColumns, kNoScan), truth_(kRows) {}

void DoaPlot::Add(double t_s, const doa::PipelineScan& scan, const std::vector<double>& truth_bearings) {
  if (scan.powers.empty()) return;
  const int row = std::clamp(static_cast<int>(t_s / duration_s_ * kRows), 0, kRows - 1);
  float* out = &db_[static_cast<size_t>(row) * kColumns];
  // Each column takes the azimuth nearest its centre (no gaps when there
  // are fewer azimuths than columns).
  const double step = kTwoPi / static_cast<double>(scan.powers.size());
  for (int x = 0; x < kColumns; ++x) {
    const double azimuth = kTwoPi * (x + 0.5) / kColumns;
    const long n = static_cast<long>(scan.powers.size());
    const long i = ((std::lround(azimuth / step) % n) + n) % n;
    out[x] = std::max(out[x], static_cast<float>(ScanDb(scan.calibrated, scan.powers[static_cast<size_t>(i)])));
  }
  truth_[static_cast<size_t>(row)] = truth_bearings;
}

Status DoaPlot::Write(const std::string& path) const {
  // A bin without a scan (scans sparser than bins) shows the nearest scan.
  std::vector<int> source_row(kRows, -1);
  for (int y = 0; y < kRows; ++y)
    if (db_[static_cast<size_t>(y) * kColumns] != kNoScan) source_row[static_cast<size_t>(y)] = y;
  for (int y = 0; y < kRows; ++y) {
    if (source_row[static_cast<size_t>(y)] >= 0) continue;
    for (int d = 1; d < kRows; ++d) {
      if (y - d >= 0 && db_[static_cast<size_t>(y - d) * kColumns] != kNoScan) { source_row[static_cast<size_t>(y)] = y - d; break; }
      if (y + d < kRows && db_[static_cast<size_t>(y + d) * kColumns] != kNoScan) { source_row[static_cast<size_t>(y)] = y + d; break; }
    }
  }
  float hi = kNoScan, lo = std::numeric_limits<float>::infinity();
  for (float v : db_)
    if (v != kNoScan) hi = std::max(hi, v), lo = std::min(lo, v);
  if (hi == kNoScan) return Status::Error("--plot: no scans to plot");
  // One scale for the whole plot: the top 40 dB at most, so that noise
  // looks like noise and a source stands out by its true margin.
  lo = std::max(lo, hi - 40.0f);
  const float span = std::max(hi - lo, 1e-3f);

  constexpr int kLeft = 80, kTop = 50, kRight = 130, kBottom = 60;
  const int width = kLeft + kColumns + kRight, height = kTop + kRows + kBottom;
  cv::Mat canvas(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::Mat grey(kRows, kColumns, CV_8UC1), colour;
  for (int y = 0; y < kRows; ++y) {
    const float* row = &db_[static_cast<size_t>(source_row[static_cast<size_t>(y)]) * kColumns];
    for (int x = 0; x < kColumns; ++x)
      grey.at<uint8_t>(y, x) = static_cast<uint8_t>(std::clamp((row[x] - lo) / span, 0.0f, 1.0f) * 255.0f);
  }
  cv::applyColorMap(grey, colour, cv::COLORMAP_VIRIDIS);  // the maps' colour map (mapping/colour_policy.h)
  colour.copyTo(canvas(cv::Rect(kLeft, kTop, kColumns, kRows)));

  // The true bearings as a dotted line (every fourth row), so that the
  // estimate under them still shows.
  const cv::Scalar black(0, 0, 0), truth_colour(60, 60, 255);
  for (int y = 0; y < kRows; y += 4)
    for (double bearing : truth_[static_cast<size_t>(source_row[static_cast<size_t>(y)])])
      cv::rectangle(canvas, cv::Rect(kLeft + ColumnOf(bearing), kTop + y, 1, 2), truth_colour, cv::FILLED);
  cv::rectangle(canvas, cv::Rect(kLeft - 1, kTop - 1, kColumns + 2, kRows + 2), black);
  const auto text = [&](const std::string& s, cv::Point at, double scale = 0.45) {
    cv::putText(canvas, s, at, cv::FONT_HERSHEY_SIMPLEX, scale, black, 1, cv::LINE_AA);
  };
  const auto centred = [&](const std::string& s, int x, int y, double scale = 0.45) {
    int base = 0;
    const cv::Size size = cv::getTextSize(s, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &base);
    text(s, {x - size.width / 2, y}, scale);
  };
  centred(title_, width / 2, 30, 0.6);
  for (int deg = 0; deg <= 360; deg += 45) {
    const int x = kLeft + static_cast<int>(deg / 360.0 * kColumns);
    cv::line(canvas, {x, kTop + kRows}, {x, kTop + kRows + 5}, black);
    centred(std::to_string(deg), x, kTop + kRows + 20);
  }
  centred("azimuth in the robot frame (deg counterclockwise: 0 ahead, 90 left)", kLeft + kColumns / 2 - 80, kTop + kRows + 45);
  const double t_step = NiceStep(duration_s_, 8);
  for (double t = 0; t <= duration_s_ + 1e-9; t += t_step) {
    const int y = kTop + static_cast<int>(t / duration_s_ * kRows);
    cv::line(canvas, {kLeft - 5, y}, {kLeft, y}, black);
    char buf[32];
    std::snprintf(buf, sizeof buf, t_step < 1 ? "%.1f" : "%.0f", t);
    int base = 0;
    const cv::Size size = cv::getTextSize(buf, cv::FONT_HERSHEY_SIMPLEX, 0.45, 1, &base);
    text(buf, {kLeft - 8 - size.width, y + 5});
  }
  text("time (s)", {8, kTop - 10});

  // Colour bar.
  const int bar_x = kLeft + kColumns + 20, bar_w = 20;
  for (int y = 0; y < kRows; ++y) {
    cv::Mat one(1, 1, CV_8UC1, cv::Scalar(255 - y * 255 / (kRows - 1))), c;
    cv::applyColorMap(one, c, cv::COLORMAP_VIRIDIS);
    const cv::Vec3b px = c.at<cv::Vec3b>(0, 0);
    cv::line(canvas, {bar_x, kTop + y}, {bar_x + bar_w, kTop + y}, cv::Scalar(px[0], px[1], px[2]));
  }
  cv::rectangle(canvas, cv::Rect(bar_x, kTop, bar_w, kRows), black);
  const double db_step = NiceStep(span, 8);
  for (double v = std::ceil(lo / db_step) * db_step; v <= hi + 1e-6; v += db_step) {
    const int y = kTop + static_cast<int>((hi - v) / span * (kRows - 1));
    cv::line(canvas, {bar_x + bar_w, y}, {bar_x + bar_w + 4, y}, black);
    char buf[32];
    std::snprintf(buf, sizeof buf, db_step < 1 ? "%.1f" : "%.0f", v);
    text(buf, {bar_x + bar_w + 7, y + 5});
  }
  // A calibrated SRP scan is sound pressure at the array; MUSIC's
  // pseudo-spectrum (and an uncalibrated SRP) has no physical unit: its dB
  // are relative, and only its shape (peaks over the floor) means anything.
  text(calibrated_ ? "dB SPL" : "dB (relative)", {bar_x - 4, kTop - 10});
  if (!calibrated_) text("no unit: peaks", {bar_x - 4, kTop + kRows + 20}, 0.38), text("over the floor", {bar_x - 4, kTop + kRows + 34}, 0.38);
  if (std::any_of(truth_.begin(), truth_.end(), [](const auto& t) { return !t.empty(); }))
    text("red dots: true bearings", {kLeft + kColumns - 190, kTop + kRows + 45});
  try {
    if (!cv::imwrite(path, canvas)) return Status::Error("cannot write " + path);
  } catch (const cv::Exception& e) {
    return Status::Error("cannot write " + path + ": " + e.err);
  }
  return OkStatus();
}

const char* FramesCsvHeader() { return "seq,t,x,y,theta_deg,method,peaks_deg"; }

void PrintFramesCsv(FILE* out, const v1::Frame& f, int64_t start_unix_ns) {
  for (const auto& scan : f.audio_scans()) {
    std::string peaks;
    for (const auto& p : scan.peaks()) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%s%.2f", peaks.empty() ? "" : ";", RadToDeg(p.azimuth()));
      peaks += buf;
    }
    const auto method = sensor::FromProto(scan.method());
    std::fprintf(out, "%llu,%.4f,%.4f,%.4f,%.3f,%s,%s\n", static_cast<unsigned long long>(f.seq()),
                static_cast<double>(f.time_unix_ns() - start_unix_ns) * 1e-9, f.pose().pose().x(), f.pose().pose().y(),
                RadToDeg(f.pose().pose().theta()), method.ok() ? sensor::MethodName(*method) : "unknown", peaks.c_str());
  }
}

FramesCsvSink::FramesCsvSink(FILE* out) : out_(out) { std::fprintf(out_, "%s\n", FramesCsvHeader()); }
FramesCsvSink::~FramesCsvSink() {
  if (out_) std::fclose(out_);
}

Status FramesCsvSink::Write(const sensor::Frame& frame) {
  PrintFramesCsv(out_, sensor::ToProto(frame), 0);
  // A reader that went away (the node stopped) is not the run's end: the
  // other sinks still take the frames.
  std::fflush(out_);
  return OkStatus();
}

Status FramesCsvSink::Finish(uint64_t) {
  std::fflush(out_);
  return OkStatus();
}

}  // namespace sonomap::agent
