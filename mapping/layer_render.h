#pragma once
// How an engine's layer is drawn as a picture: REST's
// /sites/{site}/layers/{engine}.png and `sonomap-agent sources` use this one
// function, so the same map gives the same bytes either way. The colours
// follow colour_policy.h, as the viewer's do: dB layers show the loudest
// 30 dB, probabilities 0..1, counts 0..max. Each source is a numbered marker
// with its level (or probability) and, where the engine measured sectors, a
// directivity rose over its top 15 dB.

#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/status.h"
#include "mapping/mapping_engine.h"

namespace sonomap::mapping {

// Which of the engine's rays to draw: "none", "accepted", "rejected", "all".
bool IsRaysShown(const std::string& rays_shown);

// The PNG bytes. `grid` is the site's prior map, `layer` one of the engine's
// layers on its cells, `sources` the engine's sources (strongest first),
// `rays` its rays (read only when rays_shown is not "none"; at most 3000 are
// drawn, evenly taken, as the legend says). The title names the site, the
// layer and, when not empty, `last_session` ("session 3 (r1, ended)");
// `empty_reason` (MappingEngine::EmptyReason), when not empty, is a line
// under it.
Result<std::string> RenderLayerPng(const OccupancyGrid& grid, const std::string& site, LayerGrid layer,
                                   const std::vector<MapSource>& sources, const std::vector<MapRay>& rays,
                                   const std::string& rays_shown, const std::string& last_session,
                                   const std::string& empty_reason = "");

}  // namespace sonomap::mapping
