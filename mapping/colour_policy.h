#pragma once
// The one colour policy of Sonomap's pictures. The PNG renders
// (layer_render.h) follow it, and every sonomap.v1.MapLayer carries it to
// the viewer (colour_range_db, rose_range_db), so that a map reads the same
// in a report and in the browser.
//
// - The colour map is viridis everywhere: the PNG renders and the DoA plot
//   (OpenCV's COLORMAP_VIRIDIS, common/map_io.cpp) and the viewer (d3's
//   interpolateViridis, web/src/shown.ts). Its foot is dark violet, not the
//   black of walls (drawn grey under a layer), it reads in grey print and to
//   colour-blind eyes, and rays drawn over it take hues it does not hold.
// - A layer holding few cells (under 1 in 20: the intensity map's, along the
//   walls its lasers saw) is drawn as discs around its cells, so that what
//   was observed can be seen at any scale.
// - A dB layer's scale runs from its loudest cell (rounded up to a whole dB)
//   down kLayerRangeDb; quieter cells take the scale's foot. The cells a
//   listener would point at are the loud ones: a source's direct sound falls
//   30 dB from 0.3 m to 10 m away (inverse square), and below that an SRP or
//   intensity map holds the room's diffuse floor and sidelobes, not sources.
// - A probability layer's scale is [0, 1]; any other (counts) [0, max(1, largest)].
// - A directivity rose colours and sizes its sectors over the top
//   kRoseRangeDb of the source's observed sectors: a cardioid's sides stand
//   6 dB below its front and a supercardioid's rear lobe about 12 dB, so
//   15 dB shows both patterns, with the quieter sectors at the inner ring.

#include <string>
#include <vector>

namespace sonomap::mapping {

inline constexpr double kLayerRangeDb = 30;
inline constexpr double kRoseRangeDb = 15;

inline bool IsDecibelUnit(const std::string& unit) { return unit.rfind("dB", 0) == 0; }
// What a layer of `unit` is served with as colour_range_db: kLayerRangeDb
// for dB, 0 (the scale starts at 0, as above) otherwise.
inline double LayerColourRangeDb(const std::string& unit) { return IsDecibelUnit(unit) ? kLayerRangeDb : 0; }

struct ColourRange {
  double low = 0, high = 1;
};
// The scale of a layer of `unit` holding `values` (NaN: empty cells).
ColourRange LayerColourRange(const std::string& unit, const std::vector<float>& values);

}  // namespace sonomap::mapping
