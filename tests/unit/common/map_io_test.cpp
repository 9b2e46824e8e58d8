#include "common/map_io.h"

#include <gtest/gtest.h>

#include "tests/test_dir.h"

#include <filesystem>
#include <fstream>
#include <random>

namespace sonomap {
namespace {

namespace fs = std::filesystem;

class MapIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("map_io");
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  void Write(const std::string& name, const std::string& text) { std::ofstream(Path(name)) << text; }

  fs::path dir_;
};

TEST_F(MapIoTest, SaveAndLoadIsTheSameMap) {
  OccupancyGrid grid(37, 23, 0.05, {-1.25, 3.5});
  std::mt19937 rng(7);
  const Cell values[] = {Cell::kFree, Cell::kOccupied, Cell::kUnknown};
  for (int y = 0; y < grid.height(); ++y)
    for (int x = 0; x < grid.width(); ++x) grid.set({x, y}, values[rng() % 3]);
  ASSERT_TRUE(SaveMap(grid, Path("map.yaml")).ok());
  EXPECT_TRUE(fs::exists(Path("map.pgm")));
  const auto loaded = LoadMap(Path("map.yaml"));
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  EXPECT_EQ(*loaded, grid);
}

TEST_F(MapIoTest, ImageRowsAreFlipped) {
  OccupancyGrid grid(3, 2, 1.0, {0, 0}, Cell::kFree);
  grid.set({0, 0}, Cell::kOccupied);  // bottom-left cell of the world
  ASSERT_TRUE(SaveMap(grid, Path("m.yaml")).ok());
  std::ifstream pgm(Path("m.pgm"), std::ios::binary);
  std::string magic;
  int w, h, maxval;
  pgm >> magic >> w >> h >> maxval;
  pgm.get();
  std::vector<char> pixels(6);
  pgm.read(pixels.data(), 6);
  EXPECT_EQ(magic, "P5");
  EXPECT_EQ(static_cast<uint8_t>(pixels[3]), 0);    // image row 1 (bottom), column 0: occupied
  EXPECT_EQ(static_cast<uint8_t>(pixels[0]), 254);  // image row 0 (top): free
}

TEST_F(MapIoTest, ReadsRosMapWithNegateAndComments) {
  OccupancyGrid grid(4, 4, 0.1, {0, 0}, Cell::kFree);
  grid.set({1, 2}, Cell::kOccupied);
  ASSERT_TRUE(SaveMap(grid, Path("a.yaml")).ok());
  Write("b.yaml",
        "# written by hand\nimage: \"a.pgm\"\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n"
        "negate: 1\noccupied_thresh: 0.65\nfree_thresh: 0.196\n");
  const auto loaded = LoadMap(Path("b.yaml"));
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  // Negated: the dark occupied pixel now reads as free, the light ones as occupied.
  EXPECT_EQ(loaded->at({1, 2}), Cell::kFree);
  EXPECT_EQ(loaded->at({0, 0}), Cell::kOccupied);
}

TEST_F(MapIoTest, MalformedYamlIsAClearError) {
  Write("bad1.yaml", "image: x.pgm\nresolution: fine\norigin: [0, 0, 0]\n");
  auto r = LoadMap(Path("bad1.yaml"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("resolution: expected a number, got \"fine\""), std::string::npos) << r.message();

  Write("bad2.yaml", "image: x.pgm\nresolution: 0.05\n");
  r = LoadMap(Path("bad2.yaml"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("missing key 'origin'"), std::string::npos) << r.message();

  Write("bad3.yaml", "image: x.pgm\nresolution: 0.05\norigin: [0, 0]\n");
  r = LoadMap(Path("bad3.yaml"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("origin: expected 3 numbers"), std::string::npos) << r.message();

  Write("bad4.yaml", "image: x.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: fuzzy\n");
  r = LoadMap(Path("bad4.yaml"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("mode: expected trinary, scale or raw, got \"fuzzy\""), std::string::npos);

  Write("bad5.yaml", "image: x.pgm\n  resolution: 0.05\n");
  r = LoadMap(Path("bad5.yaml"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("line 2"), std::string::npos) << r.message();
}

TEST_F(MapIoTest, MissingImageIsAClearError) {
  Write("m.yaml", "image: nowhere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n");
  const auto r = LoadMap(Path("m.yaml"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("image: file not found"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("nowhere.pgm"), std::string::npos);
  EXPECT_FALSE(LoadMap(Path("absent.yaml")).ok());
}

// A name longer than the file system allows (ENAMETOOLONG) is an error, not an
// exception: the recording fuzzer found the throwing fs::exists here.
TEST_F(MapIoTest, ImageNameTooLongIsAClearError) {
  Write("long.yaml", "image: " + std::string(300, 'a') + ".pgm\nresolution: 0.05\norigin: [0, 0, 0]\n");
  const auto r = LoadMap(Path("long.yaml"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("image: cannot open"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("File name too long"), std::string::npos) << r.message();
}

}  // namespace
}  // namespace sonomap
