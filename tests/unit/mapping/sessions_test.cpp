// Change detection, the sources' JSON form and the array's response: the
// parts of the intensity-map REST answers that are pure functions.

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <unordered_map>

#include "common/pose2.h"
#include "mapping/array_response.h"
#include "mapping/cell_key.h"
#include "mapping/map_source_json.h"
#include "mapping/source_changes.h"

namespace sonomap::mapping {
namespace {

MapSource At(double x, double y, double level) {
  MapSource s;
  s.x = x;
  s.y = y;
  s.level_db = level;
  return s;
}

TEST(SourceChangesTest, EachKindFromKnownSnapshots) {
  const std::vector<MapSource> a = {At(0, 0, 50), At(4, 0, 50), At(8, 0, 50), At(12, 0, 50), At(20, 0, 50)};
  std::vector<MapSource> b = {At(0.05, 0, 51), At(4.5, 0, 50), At(8, 0, 56), At(30, 0, 45)};
  // B observed everything near x < 16: the source at 12 is gone from there,
  // the one at 20 was not looked at.
  const PlaceLevelAt observed = [](double x, double) { return x < 16 ? std::optional<double>(kHeardAnything) : std::nullopt; };
  // A observed everything but x > 25: the source at 30 (new in B) could have
  // been there unheard, so it has not "appeared"; the one at 22 has.
  const PlaceLevelAt observed_by_a = [](double x, double) {
    return x < 25 ? std::optional<double>(kHeardAnything) : std::nullopt;
  };
  b.push_back(At(22, 0, 47));
  const auto changes = CompareSources(a, b, observed_by_a, observed, ChangeThresholds{});
  ASSERT_EQ(changes.size(), 7u);
  EXPECT_EQ(changes[0].kind, "unchanged");
  EXPECT_NEAR(*changes[0].distance_m, 0.05, 1e-12);
  EXPECT_NEAR(*changes[0].level_change_db, 1.0, 1e-12);
  EXPECT_EQ(changes[1].kind, "moved");
  EXPECT_EQ(changes[2].kind, "level_changed");
  EXPECT_NEAR(*changes[2].level_change_db, 6.0, 1e-12);
  EXPECT_EQ(changes[3].kind, "disappeared");
  EXPECT_EQ(changes[3].from->x, 12);
  EXPECT_EQ(changes[4].kind, "unobserved");
  EXPECT_EQ(changes[5].kind, "unobserved");
  EXPECT_EQ(changes[5].to->x, 30);
  EXPECT_FALSE(changes[5].from.has_value());
  EXPECT_EQ(changes[6].kind, "appeared");
  EXPECT_EQ(changes[6].to->x, 22);
}

TEST(SourceChangesTest, TheNearestPairsMatchFirst) {
  // 0.9 and 0.2 are both within the 1 m radius of the source at 0; the
  // nearer one is its match, the other has appeared.
  const PlaceLevelAt everywhere = [](double, double) { return std::optional<double>(kHeardAnything); };
  const auto changes = CompareSources({At(0, 0, 50)}, {At(0.9, 0, 50), At(0.2, 0, 50)}, everywhere, everywhere,
                                      ChangeThresholds{});
  ASSERT_EQ(changes.size(), 2u);
  EXPECT_EQ(changes[0].kind, "unchanged");
  EXPECT_EQ(changes[0].to->x, 0.2);
  EXPECT_EQ(changes[1].kind, "appeared");
  ChangeThresholds bad;
  bad.level_db = -1;
  EXPECT_EQ(bad.Validate().message(), "level_db: expected a finite number >= 0, got -1");
}

TEST(SourceChangesTest, OnlyConfidentSourcesChangeAndDoubtfulOnesMakeThemUncertain) {
  // With a minimum confidence: the confident source at 0 has gone; the one
  // at 9.1 has come where session A heard something doubtful (0.9 x 0.7 =
  // 0.63: it has appeared), the one at 30 where A's doubt was greater
  // (0.6 x 0.6 = 0.36: uncertain); the confident pair at 20 is unchanged;
  // doubtful ones alone (5, 14) are no change at all.
  const PlaceLevelAt everywhere = [](double, double) { return std::optional<double>(kHeardAnything); };
  auto with = [](double x, double conf) {
    MapSource s = At(x, 0, 40);
    s.confidence = conf;
    return s;
  };
  ChangeThresholds t;
  t.min_confidence = 0.5;
  const auto changes = CompareSources({with(0, 0.9), with(5, 0.2), with(9, 0.3), with(20, 0.7), with(30, 0.4)},
                                      {with(9.1, 0.9), with(14, 0.1), with(20.1, 0.6), with(30.2, 0.6)}, everywhere, everywhere, t);
  ASSERT_EQ(changes.size(), 4u);
  EXPECT_EQ(changes[0].kind, "unchanged");
  EXPECT_EQ(changes[0].from->x, 20);
  EXPECT_EQ(changes[1].kind, "disappeared");
  EXPECT_EQ(changes[1].from->x, 0);
  EXPECT_EQ(changes[2].kind, "appeared");
  EXPECT_EQ(changes[2].to->x, 9.1);
  EXPECT_EQ(changes[3].kind, "uncertain");
  EXPECT_EQ(changes[3].to->x, 30.2);
  // Without one, every source takes part, as before.
  EXPECT_EQ(CompareSources({with(0, 0.9), with(5, 0.2)}, {with(14, 0.1)}, everywhere, everywhere, ChangeThresholds{}).size(), 3u);
  t.min_confidence = 1.5;
  EXPECT_EQ(t.Validate().message(), "min_confidence: expected a number in [0, 1], got 1.5");
}

// A place's level decides: a source B hears where A heard as loud a sound
// (a louder source, since gone, drowned it) has not appeared; one where A's
// place sounded quieter by more than place_db has. Likewise for a source of
// A whose place B heard no quieter. Without a place level in its own
// session, the source's level stands for it.
TEST(SourceChangesTest, APlaceThatSoundedAsLoudBeforeHasNoNewSource) {
  // A's place levels: 60 dB everywhere (a loud source, since gone); B's: 40
  // dB but at its sources' places, 60.5 dB at x = 5 (a source A could not
  // have told from what it heard there) and 70 dB at x = 10 (one A would
  // have heard), and at A's source at x = 0, where B is 59.5 dB.
  const PlaceLevelAt a_heard = [](double, double) { return std::optional<double>(60); };
  const PlaceLevelAt b_heard = [](double x, double) {
    if (std::abs(x - 5) < 0.5) return std::optional<double>(60.5);
    if (std::abs(x - 10) < 0.5) return std::optional<double>(70);
    if (std::abs(x) < 0.5) return std::optional<double>(59.5);
    return std::optional<double>(40);
  };
  auto changes = CompareSources({At(0, 0, 80)}, {At(5, 0, 75), At(10, 0, 75)}, a_heard, b_heard, ChangeThresholds{});
  ASSERT_EQ(changes.size(), 3u);
  EXPECT_EQ(changes[0].kind, "unobserved");  // A's place 60 dB, B's 59.5: B may have missed it
  EXPECT_EQ(*changes[0].place_level_db, 60);
  EXPECT_EQ(*changes[0].other_place_level_db, 59.5);
  EXPECT_EQ(changes[1].kind, "unobserved");  // 60.5 dB against A's 60: not place_db (1 dB) louder
  EXPECT_EQ(changes[2].kind, "appeared");    // 70 against 60
  EXPECT_EQ(*changes[2].place_level_db, 70);
  EXPECT_EQ(*changes[2].other_place_level_db, 60);
  // B quieter where A's source stood: gone.
  const PlaceLevelAt b_quiet = [](double, double) { return std::optional<double>(40); };
  changes = CompareSources({At(0, 0, 80)}, {}, a_heard, b_quiet, ChangeThresholds{});
  ASSERT_EQ(changes.size(), 1u);
  EXPECT_EQ(changes[0].kind, "disappeared");
  // No place level of its own: the source's level (75 dB) against A's 60.
  const PlaceLevelAt unknown = [](double, double) { return std::optional<double>(kHeardAnything); };
  changes = CompareSources({}, {At(5, 0, 75)}, a_heard, unknown, ChangeThresholds{});
  ASSERT_EQ(changes.size(), 1u);
  EXPECT_EQ(changes[0].kind, "appeared");
  EXPECT_FALSE(changes[0].place_level_db.has_value());
  ChangeThresholds bad;
  bad.place_db = -1;
  EXPECT_EQ(bad.Validate().message(), "place_db: expected a finite number >= 0, got -1");
  // The seen blocks' lookup: the highest level of the blocks around the point.
  SeenBlocks blocks;
  KeepLeast(blocks, CellKey{0, 0}.Pack(), 50);
  KeepLeast(blocks, CellKey{0, 0}.Pack(), 45);  // the more sensitive look stays
  KeepLeast(blocks, CellKey{1, 0}.Pack(), 55);
  const PlaceLevelAt lookup = PlaceLevelIn(blocks, 0, 0, 0.25);
  EXPECT_EQ(*lookup(0.1, 0.1), 55);
  EXPECT_EQ(*lookup(-0.1, 0.1), 45);  // block -1 has only block 0 beside it
  EXPECT_FALSE(lookup(3, 3).has_value());
}

TEST(MapSourceJsonTest, RoundTripsAndRefusesBadInput) {
  MapSource s = At(1.5, -2.25, 61.5);
  s.direction = DegToRad(30);
  s.confidence = 0.5;
  s.sectors = {{0, DegToRad(60), 60.0, 0.05, 12}, {DegToRad(60), DegToRad(120), 0, 0, 0}};
  s.cluster_size = 2400, s.rays = 180, s.heard_share = 0.625;  // triangulation's evidence, which the fused confidence reads
  auto back = SourcesFromJson(SourcesToJson({s}));
  ASSERT_TRUE(back.ok()) << back.message();
  ASSERT_EQ(back->size(), 1u);
  const MapSource& r = (*back)[0];
  EXPECT_EQ(r.x, 1.5);
  EXPECT_EQ(r.y, -2.25);
  EXPECT_EQ(*r.level_db, 61.5);
  EXPECT_NEAR(*r.direction, DegToRad(30), 1e-12);
  EXPECT_EQ(r.cluster_size, 2400u);
  EXPECT_EQ(r.rays, 180u);
  EXPECT_EQ(r.heard_share, 0.625);
  ASSERT_EQ(r.sectors.size(), 2u);
  EXPECT_EQ(r.sectors[0].count, 12u);
  EXPECT_EQ(r.sectors[1].count, 0u);  // never observed: null level in the JSON
  EXPECT_NE(SourcesToJson({s}).find("\"level_db\":null"), std::string::npos);
  EXPECT_EQ(SourcesFromJson("{}").message(), "sources: expected a JSON array");
  EXPECT_EQ(SourcesFromJson("[{\"x\": 1}]").message(), "sources[0].y: expected a number");
}

TEST(MapSourceJsonTest, OneAngleConventionNumbersRoundedForPeopleAndTheLevelsBand) {
  MapSource s = At(1.23456789, -0.0004, 59.99999999999999);
  s.direction = DegToRad(-94);  // REST said -94 where the viewer showed 266
  s.confidence = 0.123456;
  s.level_band = LevelBand{1039.0625, 4278.125, false};
  s.sectors = {{DegToRad(300), DegToRad(360), 58.004, 0.5, 3}};
  const std::string text = SourcesToJson({s});
  for (const char* expected : {"\"x\":1.235,", "\"y\":-0,", "\"level_db\":60,", "\"direction_deg\":266,", "\"confidence\":0.1235,",
                               "\"from_deg\":300,\"to_deg\":360,\"level_db\":58,",
                               "\"level_unit\":\"dB SPL re 1 m, 1.04-4.28 kHz\"",
                               "\"level_band\":{\"min_hz\":1039.1,\"max_hz\":4278.1,\"mixed\":false}"})
    EXPECT_NE(text.find(expected), std::string::npos) << expected << " in " << text;
  auto back = SourcesFromJson(text);
  ASSERT_TRUE(back.ok()) << back.message();
  EXPECT_EQ((*back)[0].level_band, (LevelBand{1039.1, 4278.1, false}));
  EXPECT_EQ(LevelUnit(std::nullopt), "dB SPL re 1 m");
  EXPECT_EQ(LevelUnit(LevelBand{300, 800, false}), "dB SPL re 1 m, 300-800 Hz");
  EXPECT_EQ(LevelUnit(LevelBand{500, 5000, true}), "dB SPL re 1 m, 500 Hz-5 kHz, mixed bands");
}

sensor::ArrayGeometry Circle(int mics, double diameter, double height) {
  sensor::ArrayGeometry g;
  g.sample_rate_hz = 48000;
  for (int i = 0; i < mics; ++i)
    g.microphones.push_back({diameter / 2 * std::cos(kTwoPi * i / mics), diameter / 2 * std::sin(kTwoPi * i / mics), height});
  return g;
}

TEST(ArrayResponseTest, FarAwayInThePlaneIsThePlaneWaveLaw) {
  // Far and level with the array: K → 1/d², the paper's (ρ/ρ0)² J.
  const ArrayResponse level(Circle(16, 0.31, 0.9), 1000, 5000, 343, 0.0, 20);
  for (double d : {8.0, 15.0}) EXPECT_NEAR(10 * std::log10(level.Response(0.3, d) * d * d), 0.0, 0.1) << d;
}

TEST(ArrayResponseTest, ANearSourceBelowTheArrayReadsLow) {
  // 0.6 m below a 0.31 m array, 0.85 m away: the horizontal far-field
  // steering loses several dB, most of it from the elevation; far away the
  // loss goes (the slant distance is what remains).
  const ArrayResponse below(Circle(16, 0.31, 0.9), 1000, 5000, 343, 0.6, 8);
  const auto loss_db = [&](double d) { return 10 * std::log10(below.Response(0.0, d) * (d * d + 0.36)); };
  EXPECT_LT(loss_db(0.85), -3.0);
  EXPECT_GT(loss_db(0.85), -8.0);
  EXPECT_LT(loss_db(0.85), loss_db(1.5));
  EXPECT_LT(loss_db(1.5), loss_db(3.0));
  EXPECT_NEAR(loss_db(7.0), 0.0, 0.2);
  // A circular array of 16 is nearly the same all around.
  EXPECT_NEAR(10 * std::log10(below.Response(DegToRad(11.25), 1.0) / below.Response(0.0, 1.0)), 0.0, 0.3);
  // A lower band loses less than a higher one (the phase errors scale with f).
  const ArrayResponse low(Circle(16, 0.31, 0.9), 500, 1000, 343, 0.6, 8);
  EXPECT_GT(low.Response(0.0, 0.85), below.Response(0.0, 0.85));
}

// Each cell once with its least level, however many times and in whatever
// order it was observed, past the index's first growth and after Clear.
TEST(SeenLevelsTest, EachCellOnceWithItsLeastLevelAcrossGrowthAndClear) {
  SeenLevels seen;
  for (int round = 0; round < 2; ++round) {
    std::map<std::pair<int, int>, float> expected;
    for (int i = 0; i < 5000; ++i) {
      const CellKey key{(i * 37) % 61 - 30 + round, (i * 11) % 53 - 26};  // 3233 distinct cells, each several times
      const float level = static_cast<float>((i * 7919) % 1000) / 10.0f;
      seen.Observe(key, level);
      auto [it, added] = expected.try_emplace({key.x, key.y}, level);
      if (!added) it->second = std::min(it->second, level);
    }
    ASSERT_EQ(seen.levels().size(), expected.size());
    for (const auto& [key, level] : seen.levels()) EXPECT_EQ(level, expected.at({key.x, key.y})) << key.x << "," << key.y;
    seen.Clear();
    EXPECT_TRUE(seen.empty());
  }
  seen.Observe({1, 2}, kHeardAnything);
  seen.Observe({1, 2}, 40.0f);
  ASSERT_EQ(seen.levels().size(), 1u);
  EXPECT_EQ(seen.levels()[0].second, kHeardAnything);
}

// A block is stored again only when its level fell by more than the step:
// what is stored overstates the least by less than kSeenLevelStepDb.
TEST(SeenLevelsTest, ABlockIsStoredAgainOnlyWhenItFellByMoreThanTheStep) {
  std::unordered_map<int64_t, float> written{{CellKey{0, 0}.Pack(), 50.0f}, {CellKey{1, 0}.Pack(), 50.0f},
                                             {CellKey{2, 0}.Pack(), kHeardAnything}};
  SeenLevels frame;
  frame.Observe({0, 0}, 50.0f - 0.5f * kSeenLevelStepDb);  // within the step: not again
  frame.Observe({1, 0}, 50.0f - 2.0f * kSeenLevelStepDb);  // below it
  frame.Observe({2, 0}, 10.0f);                             // heard anything stays so
  frame.Observe({3, 0}, 60.0f);                             // new to the session
  frame.Observe({4, 0}, kHeardAnything);                    // new, any level
  SeenBlocks pending{{CellKey{1, 0}.Pack(), 49.5f}};        // an earlier frame's fall, not stored yet
  KeepFallen(frame, written, pending);
  const SeenBlocks expected{{CellKey{1, 0}.Pack(), 49.5f}, {CellKey{3, 0}.Pack(), 60.0f}, {CellKey{4, 0}.Pack(), kHeardAnything}};
  EXPECT_EQ(pending, expected);
  // Falls that creep below the step one at a time are caught once they add up.
  SeenBlocks creep;
  float level = 50.0f;
  int stored = 0;
  for (int look = 0; look < 100; ++look) {
    level -= 0.01f;
    SeenLevels one;
    one.Observe({0, 0}, level);
    KeepFallen(one, written, creep);
    if (!creep.empty()) {
      ++stored;
      written[CellKey{0, 0}.Pack()] = creep.begin()->second;
      creep.clear();
    }
    EXPECT_LE(written.at(CellKey{0, 0}.Pack()) - level, kSeenLevelStepDb + 1e-4f);
  }
  EXPECT_GE(stored, 8);
  EXPECT_LE(stored, 10);
}

}  // namespace
}  // namespace sonomap::mapping
