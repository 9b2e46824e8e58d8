#pragma once
// The mapping feed's and the retention's metrics as Prometheus text, for /metrics: how far
// behind it is, what it applied and what its engines cost, in all and per
// site (each maps on a lane of its own).

#include <string>
#include <vector>

#include "server/ingest/frame_retention.h"
#include "server/ingest/map_feed.h"

namespace sonomap::ingest {

std::string MapFeedPrometheus(const MapFeedStats& s, const std::vector<MapFeedSiteStats>& sites);
// The frames' retention: what it archived, deleted and gave back.
std::string FrameRetentionPrometheus(const FrameRetentionStats& s);

}  // namespace sonomap::ingest
