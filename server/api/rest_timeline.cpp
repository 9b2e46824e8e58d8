// GET /api/v1/sessions/{id}/timeline: a session frame by frame, for the
// viewer's timeline (scrubbing through a session): when each frame was, the
// robot's pose, and the DoA peaks of one method's scans as rays from the
// robot (world azimuths, each peak's height over its scan's median, as the
// ray engines weigh them); and the site's fused sources as the map showed
// them along the session (the mapping feed keeps them every 30 s of frame
// time and at each session's end, migrations/0006_source_history.sql),
// each from the session frame at which it stood. Read from the stored
// frames, a page at a time, the lock released between pages; an archived
// session's from its archive (the retention, server/storage/session_archive.h).
#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <vector>

#include "common/pose2.h"
#include "mapping/map_source_json.h"
#include "mapping/source_fusion.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "sensor/processing_options.h"
#include "wire/sensor_conversions.h"
#include "server/api/rest.h"
#include "server/storage/session_archive.h"
#include "server/api/rest_util.h"

namespace sonomap::api {
namespace json = boost::json;

namespace {
constexpr int64_t kPage = 500;
constexpr int64_t kDefaultMaxFrames = 12000;  // a 20-minute session at 10 Hz, whole
constexpr int64_t kMostFrames = 20000;

// The scan's median power, the floor a peak stands over.
double Median(std::vector<float> sorted) {
  if (sorted.empty()) return 0;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
  return sorted[sorted.size() / 2];
}
}  // namespace

RestResponse RestApi::Timeline(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"method", "max_frames", "min_confidence", "site"})) return Error(400, *bad);
  double min_confidence = 0;
  if (auto bad = ParseMinConfidence(query, mapping::kFusedMethod, min_confidence)) return Error(400, *bad);
  const auto id = ParseId(captures.at("id"));
  if (!id) return Error(400, "session id: expected a positive integer, got \"" + captures.at("id") + "\"");
  std::optional<sensor::DoaMethod> method;
  if (query.count("method")) {
    auto parsed = sensor::ParseMethod(query.at("method"));
    if (!parsed.ok()) return Error(400, "method: " + parsed.message());
    method = *parsed;
  }
  int64_t max_frames = kDefaultMaxFrames;
  if (query.count("max_frames")) {
    const auto n = ParseId(query.at("max_frames"));
    if (!n || *n < 2 || *n > kMostFrames)
      return Error(400, "max_frames: expected an integer in 2.." + std::to_string(kMostFrames) + ", got \"" + query.at("max_frames") + "\"");
    max_frames = *n;
  }
  auto found = FindSession(captures.at("id"), query);
  if (!found.record) return found.error;
  const storage::SessionRecord session = *found.record;
  // An archived session's frames come from its archive (the retention).
  std::unique_ptr<storage::ArchivedFrames> archived;
  if (session.archived) {
    std::optional<storage::SessionArchive> archive;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto record = storage::Repository(*db_).GetSessionArchive(*id);
      if (!record.ok()) return StorageError("session " + captures.at("id") + "'s archive", record.status());
      archive = std::move(record).value();
    }
    auto opened = archive ? storage::ArchivedFrames::Open(*archive, archive_dir_)
                          : Result<std::unique_ptr<storage::ArchivedFrames>>(Status::Error("no archive record"));
    if (!opened.ok())
      return Error(410, "session " + captures.at("id") + ": its frames were archived (older than the retention of site \"" +
                            session.site + "\") and its archive does not read: " + opened.message() +
                            "; its record and sources stay");
    archived = std::move(opened).value();
  }
  // Every k-th frame, so that at most max_frames are answered.
  const int64_t stride = std::max<int64_t>(1, (session.frame_count + max_frames - 1) / max_frames);
  json::array frames;
  int64_t after = 0, seen = 0, first_ns = 0, last_ns = 0;
  // Every frame's place in the feed's order, seq and time: where each of
  // the map's states falls in the session.
  struct Step {
    int64_t commit_id, seq;
    double t_s;
  };
  std::vector<Step> steps;
  for (;;) {
    std::vector<storage::FrameRow> page;
    if (archived) {
      for (storage::FrameRow row; static_cast<int64_t>(page.size()) < kPage;) {
        auto more = archived->Next(row);
        if (!more.ok()) return Error(500, "session " + captures.at("id") + "'s archive: " + more.message());
        if (!*more) break;
        page.push_back(std::move(row));
      }
    } else {
      std::lock_guard<std::mutex> lock(mutex_);
      auto rows = storage::Repository(*db_).Frames(*id, after, kPage);
      if (!rows.ok()) return StorageError("the frames of session " + captures.at("id"), rows.status());
      page = std::move(rows).value();
    }
    if (page.empty()) break;
    after = page.back().seq;
    for (const auto& row : page) {
      if (!first_ns) first_ns = row.time_unix_ns;
      last_ns = row.time_unix_ns;
      steps.push_back({row.commit_id, row.seq, static_cast<double>(row.time_unix_ns - first_ns) * 1e-9});
      if (seen++ % stride) continue;
      v1::Frame frame;
      if (!frame.ParseFromString(row.payload)) return Error(500, "session " + captures.at("id") + ": frame " + std::to_string(row.seq) + " cannot be read");
      const auto& pose = frame.pose().pose();
      const v1::AudioScan* scan = nullptr;
      for (const auto& s : frame.audio_scans()) {
        const auto its = sensor::FromProto(s.method());
        if (its.ok() && (!method || *its == *method)) {
          scan = &s;
          method = *its;  // without one asked for: the session's first
          break;
        }
      }
      json::array peaks;
      if (scan) {
        const double floor = Median(sensor::ScanPowers(*scan));
        for (const auto& p : scan->peaks()) {
          const double over = floor > 0 && p.power() > 0 ? 10 * std::log10(p.power() / floor) : 0.0;
          peaks.push_back(json::object{{"azimuth_deg", mapping::JsonDegrees(pose.theta() + p.azimuth())},
                                       {"over_median_db", mapping::JsonDecibels(over)}});
        }
      }
      frames.push_back(json::object{{"seq", row.seq},
                                    {"t_s", mapping::JsonRounded(steps.back().t_s, 1e3)},
                                    {"x", mapping::JsonMetres(pose.x())},
                                    {"y", mapping::JsonMetres(pose.y())},
                                    {"heading_deg", mapping::JsonDegrees(pose.theta())},
                                    {"peaks", std::move(peaks)}});
    }
  }
  // The map's states from the session's first frame to its end (or its
  // newest frame), the first as it stood when the session began.
  json::array history;
  if (!steps.empty()) {
    std::vector<storage::Repository::SourceHistoryRow> rows;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto read = storage::Repository(*db_).SourceHistory(session.site_id, steps.front().commit_id,
                                                          session.closed_at_commit.value_or(steps.back().commit_id));
      if (!read.ok()) return StorageError("the source history of site " + session.site, read.status());
      rows = std::move(read).value();
    }
    for (const auto& row : rows) {
      auto sources = mapping::SourcesFromJson(row.sources_json);
      if (!sources.ok()) return StorageError("the source history of site " + session.site, sources.status());
      // The session's newest frame applied by then (its first, for the state before it).
      auto at = std::upper_bound(steps.begin(), steps.end(), row.commit_id, [](int64_t c, const Step& s) { return c < s.commit_id; });
      const Step& step = at == steps.begin() ? steps.front() : *(at - 1);
      json::array listed;
      for (const auto& source : *sources)
        if (source.confidence >= min_confidence)
          listed.push_back(mapping::ListedSourceJson(source, mapping::kFusedMethod, static_cast<int>(listed.size() + 1), {0, 0}));
      history.push_back(json::object{{"from_seq", at == steps.begin() ? 0 : step.seq},
                                     {"t_s", mapping::JsonRounded(at == steps.begin() ? 0.0 : step.t_s, 1e3)},
                                     {"sources", std::move(listed)}});
    }
  }
  return Json(200, json::object{{"session", session.id},
                                {"site", session.site},
                                {"robot", session.robot},
                                {"status", session.status},
                                {"method", method ? json::value(sensor::MethodName(*method)) : json::value(nullptr)},
                                {"started_at_unix_ns", first_ns},
                                {"duration_s", mapping::JsonRounded(static_cast<double>(last_ns - first_ns) * 1e-9, 1e3)},
                                {"frame_count", seen},
                                {"every_nth_frame", stride},
                                {"frames", std::move(frames)},
                                {"sources_history", std::move(history)}});
}

}  // namespace sonomap::api
