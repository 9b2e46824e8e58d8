#include <gtest/gtest.h>

#include "tests/builders.h"
#include "tests/test_dir.h"

#include <atomic>
#include <cmath>
#include <filesystem>
#include <functional>
#include <future>
#include <limits>
#include <thread>

#include "server/ingest/frame_writer.h"
#include "wire/validation.h"

namespace sonomap::ingest {
namespace {

namespace fs = std::filesystem;
using sensor::ValidateFrame;
using sensor::ValidateHello;

v1::Hello GoodHello() { return testing::TestHello(); }
v1::Frame GoodFrame(uint64_t seq) { return testing::TestFrame(seq); }

TEST(ValidationTest, AcceptsAGoodSession) {
  const auto shape = ValidateHello(GoodHello());
  ASSERT_TRUE(shape.ok()) << shape.message();
  EXPECT_EQ(shape->azimuths, 72u);
  EXPECT_TRUE(ValidateFrame(GoodFrame(1), *shape, std::numeric_limits<int64_t>::min()).ok());
}

TEST(ValidationTest, BadHellosNameTheField) {
  v1::Hello h = GoodHello();
  h.set_robot_id("robot one");
  EXPECT_EQ(ValidateHello(h).message(),
            "hello.robot_id: expected 1-64 characters of [A-Za-z0-9._-], not starting with '.' and without \"..\", "
            "got \"robot one\"");
  // One rule for names, at ingest and in REST: what cannot be addressed in a URL is refused here.
  for (const char* site : {"..", "...", "a..b", ".hidden", ""}) {
    h = GoodHello();
    h.set_site(site);
    EXPECT_FALSE(ValidateHello(h).ok()) << site;
  }
  h = GoodHello();
  h.set_site("plant-2.hall_B");
  EXPECT_TRUE(ValidateHello(h).ok());
  h = GoodHello();
  h.mutable_processing()->set_azimuths(2);
  EXPECT_EQ(ValidateHello(h).message(), "hello.processing.azimuths: expected an integer in [4, 36000], got 2");
  h = GoodHello();
  h.mutable_array()->mutable_microphones()->RemoveLast();
  h.mutable_array()->mutable_microphones()->RemoveLast();
  h.mutable_array()->mutable_microphones()->RemoveLast();
  EXPECT_EQ(ValidateHello(h).message(), "hello.array.microphones: expected 2 to 256, got 1");
  h = GoodHello();
  *h.add_lasers() = h.lasers(0);
  EXPECT_EQ(ValidateHello(h).message(), "hello.lasers[1].name: duplicate \"front\"");
}

TEST(ValidationTest, BadFramesNameTheField) {
  const auto shape = *ValidateHello(GoodHello());
  const int64_t first = std::numeric_limits<int64_t>::min();
  v1::Frame f = GoodFrame(5);
  f.mutable_audio_scans(0)->mutable_powers()->RemoveLast();
  EXPECT_EQ(ValidateFrame(f, shape, first).message(),
            "frame 5: audio_scans[0].powers: expected 72 values (the session's azimuths), got 71");
  f = GoodFrame(5);
  f.mutable_audio_scans(0)->set_powers(7, std::nanf(""));
  EXPECT_EQ(ValidateFrame(f, shape, first).message(), "frame 5: audio_scans[0].powers[7]: expected a finite power >= 0, got nan");
  f = GoodFrame(5);
  f.mutable_pose()->mutable_pose()->set_y(std::numeric_limits<double>::infinity());
  EXPECT_EQ(ValidateFrame(f, shape, first).message(), "frame 5: pose.y: expected a finite number, got inf");
  f = GoodFrame(5);
  f.mutable_lasers(0)->set_ranges(2, -1.0f);
  EXPECT_EQ(ValidateFrame(f, shape, first).message(), "frame 5: lasers[0].ranges[2]: expected a range >= 0 or +inf, got -1");
  f = GoodFrame(5);
  f.mutable_lasers(0)->set_name("back");
  EXPECT_EQ(ValidateFrame(f, shape, first).message(), "frame 5: lasers[0].name: \"back\" was not declared in the Hello");
  f = GoodFrame(5);
  EXPECT_EQ(ValidateFrame(f, shape, f.time_unix_ns()).message(),
            "frame 5: time_unix_ns: 1700000000500000000 is not after the previous frame's 1700000000500000000");
  f = GoodFrame(5);
  f.mutable_audio_scans(0)->set_azimuth_start(7.0);
  EXPECT_EQ(ValidateFrame(f, shape, first).message(), "frame 5: audio_scans[0].azimuth_start: expected radians in [0, 2 pi), got 7");
  EXPECT_EQ(ValidateFrame(GoodFrame(0), shape, first).message(), "frame.seq: expected 1 or more, got 0");
  f = GoodFrame(5);
  f.mutable_audio_scans()->RemoveLast();
  EXPECT_EQ(ValidateFrame(f, shape, first).message(),
            "frame 5: audio_scans: expected 2 scans (one per method of the Hello), got 1");
  f = GoodFrame(5);
  f.mutable_audio_scans()->SwapElements(0, 1);
  EXPECT_EQ(ValidateFrame(f, shape, first).message(),
            "frame 5: audio_scans[0].method: expected DOA_METHOD_SRP (the Hello's order), got DOA_METHOD_MUSIC");
}

// Every number of a frame is finite and what its Hello declared: a NaN band
// once reached the engines and broke a site's sources for good, and a band
// changed a little in each frame made every frame recompute the array's
// response (issue 24's two high findings).
TEST(ValidationTest, EveryNumberOfAFrameIsCheckedAgainstItsHello) {
  const auto shape = *ValidateHello(GoodHello());
  const int64_t first = std::numeric_limits<int64_t>::min();
  const double nan = std::nan("");
  const auto refused = [&](const std::function<void(v1::Frame&)>& change) {
    v1::Frame f = GoodFrame(5);
    change(f);
    return ValidateFrame(f, shape, first).message();
  };
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_audio_scans(0)->set_band_min_hz(nan); }),
            "frame 5: audio_scans[0].band_hz: expected [1000, 5000] (the bins of the Hello's band, window and rate), got [nan, 5000]");
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_audio_scans(1)->set_band_max_hz(5000.5); }),
            "frame 5: audio_scans[1].band_hz: expected [1000, 5000] (the bins of the Hello's band, window and rate), got [1000, 5000.5]");
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_audio_scans(1)->set_unit(v1::SCAN_POWER_UNIT_MEAN_SQUARE_PA2); }),
            "frame 5: audio_scans[1].unit: expected DIMENSIONLESS for DOA_METHOD_MUSIC, got SCAN_POWER_UNIT_MEAN_SQUARE_PA2");
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_audio_scans(0)->set_unit(v1::SCAN_POWER_UNIT_UNSPECIFIED); }),
            "frame 5: audio_scans[0].unit: expected MEAN_SQUARE_PA2 or DIMENSIONLESS for DOA_METHOD_SRP, got SCAN_POWER_UNIT_UNSPECIFIED");
  EXPECT_EQ(refused([&](v1::Frame& f) {
              f.mutable_audio_scans(0)->set_window_start_unix_ns(f.time_unix_ns() + 10);
              f.mutable_audio_scans(0)->set_window_end_unix_ns(f.time_unix_ns());
            }),
            "frame 5: audio_scans[0].window_unix_ns: expected start <= end around the frame's time 1700000000500000000, got "
            "[1700000000500000010, 1700000000500000000]");
  EXPECT_EQ(refused([&](v1::Frame& f) {
              auto& p = *f.mutable_audio_scans(0)->add_peaks();
              p.set_azimuth(1);
              p.set_power(nan);
            }),
            "frame 5: audio_scans[0].peaks[0]: expected an azimuth in [0, 2 pi), a finite power >= 0 and a width in [0, 2 pi], got 1, nan, 0");
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_true_pose()->set_theta(nan); }),
            "frame 5: true_pose.theta: expected a finite number within 1e6, got nan");
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_pose()->mutable_pose()->set_x(1e300); }),
            "frame 5: pose.x: expected metres within 1e6, got 1e+300");
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_lasers(0)->mutable_mounting()->set_x(nan); }),
            "frame 5: lasers[0].mounting: expected the Hello's (0.2, 0, 0), got (nan, 0, 0)");
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_lasers(0)->set_angle_increment(0.5); }),
            "frame 5: lasers[0].angles: expected angle_min -2.35619 and angle_increment 0.523599 (the Hello's), got -2.35619 and 0.5");
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_lasers(0)->set_range_max(std::numeric_limits<double>::infinity()); }),
            "frame 5: lasers[0].range_max: expected the Hello's 30, got inf");
  EXPECT_EQ(refused([&](v1::Frame& f) { f.mutable_lasers(0)->set_time_unix_ns(0); }),
            "frame 5: lasers[0].time_unix_ns: expected within 60 s of the frame's 1700000000500000000, got 0");
}

TEST(ValidationTest, AnArrayIsARobotsArray) {
  v1::Hello h = GoodHello();
  *h.mutable_array()->mutable_microphones(1) = h.array().microphones(0);
  EXPECT_EQ(ValidateHello(h).message(), "hello.array.microphones[1]: at the same point as microphones[0] (expected at least 1 mm apart)");
  h = GoodHello();
  h.mutable_array()->mutable_microphones(2)->set_x(50);
  EXPECT_EQ(ValidateHello(h).message(), "hello.array.microphones[0]: expected within 1 m of the array's centre, got 12.425 m");
}

TEST(ValidationTest, BadProcessingInAHelloNamesTheField) {
  v1::Hello h = GoodHello();
  h.mutable_processing()->set_azimuths(100000000);
  EXPECT_EQ(ValidateHello(h).message(), "hello.processing.azimuths: expected an integer in [4, 36000], got 100000000");
  h = GoodHello();
  h.mutable_processing()->clear_methods();
  EXPECT_EQ(ValidateHello(h).message(), "hello.processing.methods: expected at least one of srp, srp_phat, music");
  h = GoodHello();
  h.mutable_processing()->set_window_s(0);
  EXPECT_EQ(ValidateHello(h).message(), "hello.processing.window_s: expected a window in (0, 1] s of at least 16 samples, got 0");
  h = GoodHello();
  h.mutable_processing()->set_band_max_hz(9000);
  EXPECT_EQ(ValidateHello(h).message(), "hello.processing.band_hz[1]: expected at most fs/2 = 8000 Hz, got 9000");
}

class FrameWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("writer");
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::unique_ptr<storage::Database> Open() {
    auto db = storage::Database::Open((dir_ / "db").string());
    EXPECT_TRUE(db.ok()) << db.message();
    return std::move(db).value();
  }
  // A site, a robot and a session, created on the writer thread.
  int64_t MakeSession(FrameWriter& writer) {
    std::promise<int64_t> id;
    writer.Post([&](storage::Repository& repo) {
      const auto site = repo.FindOrCreateSite({"lab", "map", 0.05, 0, 0, 1, 1}, 1);
      const auto robot = repo.FindOrCreateRobot("r1", 1);
      id.set_value(*repo.CreateSession(site->id, *robot, 1, "hello"));
    });
    return id.get_future().get();
  }
  fs::path dir_;
};

TEST_F(FrameWriterTest, EveryFrameIsAnsweredAndStoredOnce) {
  FrameWriter writer(Open(), {64, 100000});
  const int64_t session = MakeSession(writer);
  // Four producers, each sending seq 1..500 of the same session: every
  // frame arrives four times and must be stored once.
  std::atomic<int> done{0}, stored{0}, errors{0};
  std::vector<std::thread> producers;
  for (int p = 0; p < 4; ++p)
    producers.emplace_back([&] {
      for (int64_t seq = 1; seq <= 500; ++seq)
        while (!writer.Submit({session, seq, seq, 0, "payload"}, [&](const Status& s, FrameWriter::Outcome outcome) {
          if (!s.ok()) ++errors;
          if (outcome == FrameWriter::Outcome::kStored) ++stored;
          if (outcome == FrameWriter::Outcome::kConflict) ++errors;
          ++done;
        }))
          std::this_thread::yield();
    });
  for (auto& t : producers) t.join();
  writer.Stop();
  EXPECT_EQ(done, 2000);
  EXPECT_EQ(errors, 0);
  EXPECT_EQ(stored, 500);
  const auto stats = writer.stats();
  EXPECT_EQ(stats.frames_committed, 2000u);
  EXPECT_EQ(stats.frames_new, 500u);
  EXPECT_LT(stats.batches, 2000u);  // grouped
  // Durable: a fresh connection sees them all.
  auto db = Open();
  storage::Repository repo(*db);
  EXPECT_EQ((*repo.GetSession(session))->frame_count, 500);
}

TEST_F(FrameWriterTest, CallbackSeesTheFrameInTheDatabase) {
  FrameWriter writer(Open());
  const int64_t session = MakeSession(writer);
  auto reader = Open();  // a second connection, as the REST side would use
  storage::Repository repo(*reader);
  std::promise<int64_t> seen;
  writer.Submit({session, 1, 1, 0, "x"}, [&](const Status&, FrameWriter::Outcome) { seen.set_value(*repo.LastSeq(session)); });
  EXPECT_EQ(seen.get_future().get(), 1);
}

TEST_F(FrameWriterTest, AFullQueueRefusesAndStopDrains) {
  FrameWriter writer(Open(), {16, 10});
  const int64_t session = MakeSession(writer);
  // Hold the writer thread so the queue fills.
  std::promise<void> release;
  auto released = release.get_future().share();
  writer.Post([released](storage::Repository&) { released.wait(); });
  int accepted = 0, refused = 0;
  std::atomic<int> callbacks{0};
  for (int64_t seq = 1; seq <= 20; ++seq)
    (writer.Submit({session, seq, seq, 0, "x"}, [&](const Status&, FrameWriter::Outcome) { ++callbacks; }) ? accepted : refused)++;
  EXPECT_EQ(accepted, 10);
  EXPECT_EQ(refused, 10);
  release.set_value();
  writer.Stop();  // commits what was queued
  EXPECT_EQ(callbacks, 10);
  EXPECT_FALSE(writer.Submit({session, 99, 99, 0, "x"}, [](const Status&, FrameWriter::Outcome) {}));
  auto db = Open();
  storage::Repository repo(*db);
  EXPECT_EQ(*repo.LastSeq(session), 10);
}

}  // namespace
}  // namespace sonomap::ingest
