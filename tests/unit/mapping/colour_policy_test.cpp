// The one colour policy (mapping/colour_policy.h) that the PNG renders use
// and every MapLayer carries to the viewer (web/tests/layerModel.test.ts
// checks the viewer's side with the same cases).

#include "mapping/colour_policy.h"

#include <gtest/gtest.h>

#include <cmath>

namespace sonomap::mapping {
namespace {

TEST(ColourPolicyTest, ScalesByUnit) {
  const std::vector<float> values = {20.2f, 51.5f, 64.3f, std::nanf("")};
  const ColourRange db = LayerColourRange("dB re 1 m", values);
  EXPECT_DOUBLE_EQ(db.high, 65);  // the loudest, rounded up to a whole dB
  EXPECT_DOUBLE_EQ(db.low, 35);   // and kLayerRangeDb below
  const ColourRange counts = LayerColourRange("frames", values);
  EXPECT_DOUBLE_EQ(counts.low, 0);
  EXPECT_NEAR(counts.high, 64.3, 1e-4);
  EXPECT_DOUBLE_EQ(LayerColourRange("frames", {0.5f}).high, 1);
  const ColourRange p = LayerColourRange("probability", {0.2f});
  EXPECT_DOUBLE_EQ(p.low, 0);
  EXPECT_DOUBLE_EQ(p.high, 1);
  // What the viewer is told.
  EXPECT_DOUBLE_EQ(LayerColourRangeDb("dB re 1 m"), kLayerRangeDb);
  EXPECT_DOUBLE_EQ(LayerColourRangeDb("probability"), 0);
}

}  // namespace
}  // namespace sonomap::mapping
