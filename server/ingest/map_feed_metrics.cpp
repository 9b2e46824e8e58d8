#include "server/ingest/map_feed_metrics.h"

#include <cstdio>

namespace sonomap::ingest {

std::string MapFeedPrometheus(const MapFeedStats& s, const std::vector<MapFeedSiteStats>& sites) {
  char text[768];
  std::snprintf(text, sizeof text,
                "# HELP sonomap_map_lag_items Committed frames and session ends not yet applied by the mapping engines.\n"
                "# TYPE sonomap_map_lag_items gauge\nsonomap_map_lag_items %lld\n"
                "# HELP sonomap_map_frames_applied_total Frames applied by the mapping feed.\n"
                "# TYPE sonomap_map_frames_applied_total counter\nsonomap_map_frames_applied_total %llu\n"
                "# HELP sonomap_map_engine_errors_total Frames an engine could not use (skipped).\n"
                "# TYPE sonomap_map_engine_errors_total counter\nsonomap_map_engine_errors_total %llu\n"
                "# HELP sonomap_map_engine_cpu_seconds_total CPU time spent in the mapping engines.\n"
                "# TYPE sonomap_map_engine_cpu_seconds_total counter\nsonomap_map_engine_cpu_seconds_total %.6f\n",
                static_cast<long long>(s.lag()), static_cast<unsigned long long>(s.frames_applied),
                static_cast<unsigned long long>(s.engine_errors), s.engine_cpu_s);
  // Per site (each maps on a lane of its own): how far behind, and what it costs.
  std::string out = text;
  if (!sites.empty())
    out += "# HELP sonomap_map_site_lag_seconds While a site's mapping is behind: the age of the newest frame it applied.\n"
           "# TYPE sonomap_map_site_lag_seconds gauge\n"
           "# HELP sonomap_map_site_behind 1 while a site has committed items its mapping has not applied.\n"
           "# TYPE sonomap_map_site_behind gauge\n"
           "# HELP sonomap_map_site_engine_cpu_seconds_total CPU time spent in a site's mapping engines.\n"
           "# TYPE sonomap_map_site_engine_cpu_seconds_total counter\n";
  for (const auto& site : sites) {
    char line[512];
    // Site names are [A-Za-z0-9._-] (common/names.h): nothing to escape in a label.
    std::snprintf(line, sizeof line,
                  "sonomap_map_site_lag_seconds{site=\"%s\"} %.3f\nsonomap_map_site_behind{site=\"%s\"} %d\n"
                  "sonomap_map_site_engine_cpu_seconds_total{site=\"%s\"} %.6f\n",
                  site.site.c_str(), site.lag_s, site.site.c_str(), site.behind ? 1 : 0, site.site.c_str(), site.engine_cpu_s);
    out += line;
  }
  return out;
}

std::string FrameRetentionPrometheus(const FrameRetentionStats& s) {
  char text[1536];
  std::snprintf(text, sizeof text,
                "# HELP sonomap_retention_sessions_archived_total Sessions whose frames went to the archive.\n"
                "# TYPE sonomap_retention_sessions_archived_total counter\nsonomap_retention_sessions_archived_total %llu\n"
                "# HELP sonomap_retention_frames_deleted_total Archived frames deleted from the database.\n"
                "# TYPE sonomap_retention_frames_deleted_total counter\nsonomap_retention_frames_deleted_total %llu\n"
                "# HELP sonomap_retention_archive_bytes_total Bytes of archives written.\n"
                "# TYPE sonomap_retention_archive_bytes_total counter\nsonomap_retention_archive_bytes_total %llu\n"
                "# HELP sonomap_retention_pages_freed_total Database pages given back to the file system.\n"
                "# TYPE sonomap_retention_pages_freed_total counter\nsonomap_retention_pages_freed_total %llu\n"
                "# HELP sonomap_retention_errors_total Sessions that could not be archived (their frames stay).\n"
                "# TYPE sonomap_retention_errors_total counter\nsonomap_retention_errors_total %llu\n"
                "# HELP sonomap_retention_waiting_sessions Sessions past the retention whose site's maps have not stored them yet.\n"
                "# TYPE sonomap_retention_waiting_sessions gauge\nsonomap_retention_waiting_sessions %llu\n",
                static_cast<unsigned long long>(s.sessions_archived), static_cast<unsigned long long>(s.frames_deleted),
                static_cast<unsigned long long>(s.bytes_archived), static_cast<unsigned long long>(s.pages_freed),
                static_cast<unsigned long long>(s.errors), static_cast<unsigned long long>(s.waiting_for_maps));
  return text;
}

}  // namespace sonomap::ingest
