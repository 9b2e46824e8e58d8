#include "robot_agent/outputs.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/pose2.h"
#include "sensor/proto_conversions.h"

namespace sonomap::agent {

double ScanDb(bool calibrated, double power) {
  const double ref = calibrated ? 20e-6 * 20e-6 : 1.0;
  return 10.0 * std::log10(std::max(power, 1e-30) / ref);
}

void WriteDoaCsvHeader(FILE* csv, int azimuths) {
  std::fprintf(csv, "t,peaks_deg,peaks_db");
  for (int i = 0; i < azimuths; ++i) std::fprintf(csv, ",p%d", i);
  std::fprintf(csv, "\n");
}

void WriteDoaCsvRow(FILE* csv, const doa::AudioScan& scan, double fs) {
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

Status WriteDoaPlot(const std::string& path, const std::vector<std::vector<float>>& rows_db) {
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

const char* FramesCsvHeader() { return "seq,t,x,y,theta_deg,method,peaks_deg"; }

void PrintFramesCsv(const v1::Frame& f, int64_t start_unix_ns) {
  for (const auto& scan : f.audio_scans()) {
    std::string peaks;
    for (const auto& p : scan.peaks()) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%s%.2f", peaks.empty() ? "" : ";", RadToDeg(p.azimuth()));
      peaks += buf;
    }
    const auto method = sensor::FromProto(scan.method());
    std::printf("%llu,%.4f,%.4f,%.4f,%.3f,%s,%s\n", static_cast<unsigned long long>(f.seq()),
                static_cast<double>(f.time_unix_ns() - start_unix_ns) * 1e-9, f.pose().pose().x(), f.pose().pose().y(),
                RadToDeg(f.pose().pose().theta()), method.ok() ? sensor::MethodName(*method) : "unknown", peaks.c_str());
  }
}

}  // namespace sonomap::agent
