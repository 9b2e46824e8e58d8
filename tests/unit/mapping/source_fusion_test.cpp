// Fusion's rules (source_fusion.h) on small maps: candidates of engines
// that agree are one source; an intensity maximum on a wall behind a source
// the ray engines place in free space is that source's, unless a wall
// stands between; placement follows what the lasers see.

#include "mapping/source_fusion.h"

#include <gtest/gtest.h>

namespace sonomap::mapping {
namespace {

// A 6 m x 4 m room at 0.05 m: walls (occupied) one cell thick around free
// floor, a 0.5 m box (a machine's body) at (4.5, 2.5).
OccupancyGrid Room() {
  OccupancyGrid map(120, 80, 0.05, {0, 0}, Cell::kFree);
  for (int x = 0; x < 120; ++x) map.set({x, 0}, Cell::kOccupied), map.set({x, 79}, Cell::kOccupied);
  for (int y = 0; y < 80; ++y) map.set({0, y}, Cell::kOccupied), map.set({119, y}, Cell::kOccupied);
  for (int x = 85; x < 95; ++x)
    for (int y = 45; y < 55; ++y) map.set({x, y}, Cell::kOccupied);
  return map;
}

MapSource At(double x, double y, double confidence, std::optional<double> level = std::nullopt) {
  MapSource s;
  s.x = x, s.y = y, s.confidence = confidence, s.level_db = level;
  return s;
}

// Near a wall, triangulation's crossing of the rays places the source where
// it found it, the intensity maximum otherwise; level and directivity are
// intensity's either way.
TEST(SourceFusionTest, EnginesThatAgreeAreOneSourceOnAWallAtTriangulationsCrossingElseTheIntensityMaximum) {
  MapSource crossing = At(2.1, 0.2, 0.8);
  crossing.cluster_size = 2400, crossing.rays = 180, crossing.heard_share = 0.7;
  const auto fused = FuseSources({{"intensity", {At(2.0, 0.08, 0.9, 70)}},
                                  {"triangulation", {crossing}},
                                  {"raytrace_plain", {At(1.9, 0.25, 0.7)}}},
                                 Room());
  ASSERT_EQ(fused.size(), 1u);
  EXPECT_DOUBLE_EQ(fused[0].x, 2.1);
  EXPECT_DOUBLE_EQ(fused[0].y, 0.2);
  EXPECT_EQ(fused[0].level_db, 70);
  EXPECT_EQ(fused[0].placement, "on_wall");
  EXPECT_EQ(fused[0].engines, (std::vector<std::string>{"intensity", "raytrace_plain", "triangulation"}));
  EXPECT_GT(*fused[0].uncertainty_m, 0.1);
  EXPECT_LT(*fused[0].uncertainty_m, 0.3);
  // What it rests on: its triangulation member's evidence.
  EXPECT_EQ(fused[0].cluster_size, 2400u);
  EXPECT_EQ(fused[0].rays, 180u);
  EXPECT_EQ(fused[0].heard_share, 0.7);

  const auto without = FuseSources({{"intensity", {At(2.0, 0.08, 0.9, 70)}}, {"raytrace_plain", {At(1.9, 0.25, 0.7)}}}, Room());
  ASSERT_EQ(without.size(), 1u);
  EXPECT_DOUBLE_EQ(without[0].x, 2.0);
  EXPECT_DOUBLE_EQ(without[0].y, 0.08);
  EXPECT_FALSE(without[0].cluster_size);
}

TEST(SourceFusionTest, SoundOnTheWallBehindAFreeStandingSourceIsThatSources) {
  // Rays meet at (2, 1.2), in free space; intensity put the sound on the wall 1.1 m behind.
  const auto fused = FuseSources({{"intensity", {At(2.0, 0.08, 0.9, 65)}}, {"triangulation", {At(2.0, 1.2, 0.8)}}}, Room());
  ASSERT_EQ(fused.size(), 1u);
  EXPECT_DOUBLE_EQ(fused[0].x, 2.0);
  EXPECT_DOUBLE_EQ(fused[0].y, 1.2);
  EXPECT_EQ(fused[0].level_db, 65);
  EXPECT_EQ(fused[0].placement, "unseen");
  EXPECT_EQ(fused[0].engines, (std::vector<std::string>{"intensity", "triangulation"}));
}

TEST(SourceFusionTest, AWallBetweenKeepsThemApart) {
  OccupancyGrid map = Room();
  for (int x = 30; x < 50; ++x) map.set({x, 12}, Cell::kOccupied);  // a wall at y = 0.6 under the free source
  const auto fused = FuseSources({{"intensity", {At(2.0, 0.08, 0.9, 65)}}, {"triangulation", {At(2.0, 1.2, 0.8)}}}, map);
  EXPECT_EQ(fused.size(), 2u);
  // Too far behind (over kBehindM) keeps them apart too.
  EXPECT_EQ(FuseSources({{"intensity", {At(2.0, 0.08, 0.9)}}, {"triangulation", {At(2.0, 2.0, 0.8)}}}, Room()).size(), 2u);
}

TEST(SourceFusionTest, APlacementOnABodyIsFreeStanding) {
  const auto fused = FuseSources({{"intensity", {At(4.5, 2.3, 0.9, 60)}}, {"raytrace", {At(4.45, 2.35, 0.6)}}}, Room());
  ASSERT_EQ(fused.size(), 1u);
  EXPECT_EQ(fused[0].placement, "free_standing");
  EXPECT_FALSE(*fused[0].on_wall);
}

TEST(SourceFusionTest, EachEngineGivesOneCandidatePerSourceAndMoreSupportRanksFirst) {
  // Two triangulation candidates 0.3 m apart are two sources; the one the
  // intensity engine backs ranks first.
  const auto fused = FuseSources({{"triangulation", {At(2.0, 2.0, 0.9), At(2.3, 2.0, 0.5)}}, {"intensity", {At(2.3, 2.05, 0.4, 50)}}},
                                 Room());
  ASSERT_EQ(fused.size(), 2u);
  EXPECT_EQ(fused[0].engines.size(), 2u);
  EXPECT_NEAR(fused[0].x, 2.3, 1e-9);
  EXPECT_EQ(fused[1].engines, (std::vector<std::string>{"triangulation"}));
  EXPECT_GE(fused[0].confidence, fused[1].confidence);
}

// The table's shape, whatever its sample: more engines agreeing earn more
// confidence, and a ray engine alone on a long wall (where reflections
// land) earns less than on a compact body; every value is a probability.
TEST(SourceFusionTest, ConfidenceGrowsWithSupportAndDoubtsARayEngineAloneOnAWall) {
  const std::vector<std::string> all = {"intensity", "raytrace", "raytrace_plain", "triangulation"};
  for (const char* placement : {"on_wall", "free_standing", "unseen"}) {
    const double one = SupportConfidence({"raytrace_plain"}, placement), four = SupportConfidence(all, placement);
    EXPECT_GT(four, one) << placement;
    EXPECT_GT(one, 0) << placement;
    EXPECT_LT(four, 1) << placement;
  }
  EXPECT_LT(SupportConfidence({"raytrace_plain"}, "on_wall"), SupportConfidence({"raytrace_plain"}, "free_standing"));
  EXPECT_LT(SupportConfidence({"raytrace_plain"}, "on_wall"), kFusedConfidence);
  EXPECT_GE(SupportConfidence(all, "on_wall"), kFusedConfidence);
  EXPECT_EQ(SupportConfidence({}, "on_wall"), 0);
}

// A site whose frames carry only the SRP scan has the intensity engine and
// no ray engine: a source intensity alone found there is as likely right as
// any source intensity found on the generated worlds, not as one that every
// ray engine missed (which is most often a reflection).
TEST(SourceFusionTest, AnEngineWithoutInputIsNoEvidenceAgainstASource) {
  const std::vector<std::string> all = {"intensity", "raytrace", "raytrace_plain", "triangulation"};
  for (const char* placement : {"on_wall", "free_standing", "unseen"}) {
    EXPECT_EQ(SupportConfidence({"intensity"}, placement, all), SupportConfidence({"intensity"}, placement)) << placement;
    EXPECT_GT(SupportConfidence({"intensity"}, placement, {"intensity"}), SupportConfidence({"intensity"}, placement))
        << placement;
    // With every engine silent but intensity, a source's other support is unknown, not absent.
    EXPECT_EQ(SupportConfidence({"intensity", "triangulation"}, placement, {"intensity"}),
              SupportConfidence({"intensity"}, placement, {"intensity"}))
        << placement;
  }
  EXPECT_GE(SupportConfidence({"intensity"}, "on_wall", {"intensity"}), kFusedConfidence);
  EXPECT_EQ(SupportConfidence({"raytrace"}, "on_wall", {"intensity"}), 0);

  // The same candidate, with the ray engines running and silent, or without input.
  const auto alone = [](bool rays_had_input) {
    return FuseSources({{"intensity", {At(2.0, 0.08, 0.9, 70)}},
                        {"raytrace", {}, rays_had_input},
                        {"raytrace_plain", {}, rays_had_input},
                        {"triangulation", {}, rays_had_input}},
                       Room());
  };
  const auto silent = alone(true), without_input = alone(false);
  ASSERT_EQ(silent.size(), 1u);
  ASSERT_EQ(without_input.size(), 1u);
  EXPECT_EQ(silent[0].confidence, EvidenceConfidence(silent[0]));  // all four ran: the evidence model
  EXPECT_EQ(without_input[0].confidence, SupportConfidence({"intensity"}, without_input[0].placement, {"intensity"}));
  EXPECT_GT(without_input[0].confidence, silent[0].confidence);
}

// The evidence model's shape, whatever its sample: a source triangulation
// found is likelier right the more its rays cross and the more of the
// scans in range of it heard it (a reflection draws rays from few places);
// a strong crossing alone is listed, a weak one on a wall or in free space
// is not; the ray-tracing
// engines alone on a long wall (where mirror images land) are doubted.
TEST(SourceFusionTest, TriangulationsEvidenceWeighsInTheConfidence) {
  const auto source = [](uint32_t points, double heard_share, const char* placement) {
    MapSource s;
    s.engines = {"triangulation"}, s.placement = placement, s.cluster_size = points, s.heard_share = heard_share;
    return s;
  };
  for (const char* placement : {"on_wall", "free_standing", "unseen"}) {
    EXPECT_LT(EvidenceConfidence(source(300, 0.5, placement)), EvidenceConfidence(source(3000, 0.5, placement))) << placement;
    EXPECT_LT(EvidenceConfidence(source(1000, 0.3, placement)), EvidenceConfidence(source(1000, 0.8, placement))) << placement;
    EXPECT_GE(EvidenceConfidence(source(5000, 0.8, placement)), kFusedConfidence) << placement;
  }
  // A weak crossing on a wall or in free space (where a machine's body would
  // be seen) is not listed.
  for (const char* placement : {"on_wall", "unseen"})
    EXPECT_LT(EvidenceConfidence(source(200, 0.25, placement)), kFusedConfidence) << placement;
  MapSource mirror;
  mirror.engines = {"raytrace", "raytrace_plain"}, mirror.placement = "on_wall";
  EXPECT_LT(EvidenceConfidence(mirror), kFusedConfidence);
  mirror.placement = "free_standing";
  EXPECT_GE(EvidenceConfidence(mirror), kFusedConfidence);
  // Evidence a source does not carry (a list stored before it did) is
  // neither for nor against it.
  MapSource unknown = source(1000, 0.5, "unseen");
  unknown.cluster_size.reset(), unknown.heard_share.reset();
  EXPECT_DOUBLE_EQ(EvidenceConfidence(unknown), EvidenceConfidence(source(1000, 0.5, "unseen")));
  // Every engine agreeing is listed wherever it stands.
  MapSource all = source(1000, 0.5, "on_wall");
  all.engines = {"intensity", "raytrace", "raytrace_plain", "triangulation"};
  EXPECT_GE(EvidenceConfidence(all), kFusedConfidence);
}

// Rays that meet behind a wall, where the lasers saw no free space, meet at
// a mirror image of a source in the room: no source there.
TEST(SourceFusionTest, RaysThatMeetBeyondWhatTheLasersSeeAreAnImage) {
  OccupancyGrid map(160, 80, 0.05, {0, 0}, Cell::kUnknown);
  const OccupancyGrid room = Room();
  for (int y = 0; y < 80; ++y)
    for (int x = 0; x < 120; ++x) map.set({x, y}, room.at({x, y}));
  MapSource image = At(7.0, 2.0, 0.9), inside = At(5.0, 2.0, 0.9);
  image.cluster_size = inside.cluster_size = 3000, image.heard_share = inside.heard_share = 0.9;
  const auto fused = FuseSources({{"triangulation", {image, inside}}}, map);
  ASSERT_EQ(fused.size(), 1u);
  EXPECT_DOUBLE_EQ(fused[0].x, 5.0);
}

TEST(SourceFusionTest, NoCandidatesNoSources) { EXPECT_TRUE(FuseSources({{"intensity", {}}}, Room()).empty()); }

}  // namespace
}  // namespace sonomap::mapping
