// The viewer channel's publisher on a real mapping feed and SQLite file,
// with an engine of the test's own (frames per cell of the robot's
// position, as a layer) and a sink that keeps what it is sent: the
// snapshot, the deltas (only the cells that changed, applying to what the
// snapshot held), sources and robots, session events, refusals that name
// what was wrong. (The session queue's coalescing: tests/unit/net.)

#include "server/live/viewer_hub.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <future>
#include <map>
#include <mutex>
#include <thread>

#include "mapping/colour_policy.h"
#include "wire/map_conversions.h"
#include "server/ingest/frame_writer.h"
#include "server/ingest/ingest_service.h"
#include "sonomap/v1/viewer.pb.h"
#include "tests/builders.h"
#include "tests/test_dir.h"

namespace sonomap::live {
namespace {

namespace fs = std::filesystem;

// Frames per cell of the robot's position, as the layer "count"; the source
// is the busiest cell.
class CountEngine : public mapping::MappingEngine {
 public:
  // While hold->closed, AddFrame waits (hold->waiting says so): the feed is
  // busy, as a loaded machine's or a rebuilding one's is.
  struct Hold {
    std::atomic<bool> closed{false}, waiting{false};
  };
  CountEngine(const OccupancyGrid& grid, std::shared_ptr<Hold> hold)
      : width_(grid.width()), height_(grid.height()), resolution_(grid.resolution()), hold_(std::move(hold)) {}
  std::string name() const override { return "count"; }
  Status AddFrame(const mapping::FrameOrigin&, const sensor::Frame& frame, mapping::ChangeSet& changed) override {
    hold_->waiting = hold_->closed.load();
    while (hold_->closed) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    hold_->waiting = false;
    const mapping::CellKey key{static_cast<int32_t>(std::floor(frame.pose.x / resolution_)),
                               static_cast<int32_t>(std::floor(frame.pose.y / resolution_))};
    ++hits_[key.Pack()];
    changed.Touch(key);
    return OkStatus();
  }
  Status EndSession(int64_t, mapping::ChangeSet&) override { return OkStatus(); }
  std::string CellBytes(mapping::CellKey key) const override {
    const auto it = hits_.find(key.Pack());
    return it == hits_.end() ? "" : std::to_string(it->second);
  }
  Status LoadCell(mapping::CellKey key, std::string_view bytes) override {
    hits_[key.Pack()] = std::stoll(std::string(bytes));
    return OkStatus();
  }
  std::string StateBytes() const override { return ""; }
  Status LoadState(std::string_view) override { return OkStatus(); }
  std::vector<std::string> LayerNames() const override { return {"count"}; }
  Result<mapping::LayerGrid> Layer(const std::string& name) const override {
    if (name != "count") return Status::Error("layer \"" + name + "\": engine count has count");
    mapping::LayerGrid grid;
    grid.unit = "frames";
    grid.values.assign(static_cast<size_t>(width_ * height_), std::nanf(""));
    for (const auto& [packed, n] : hits_) {
      const auto key = mapping::CellKey::Unpack(packed);
      if (key.x >= 0 && key.y >= 0 && key.x < width_ && key.y < height_)
        grid.values[static_cast<size_t>(key.y * width_ + key.x)] = static_cast<float>(n);
    }
    return grid;
  }
  std::vector<mapping::MapSource> MapSources() const override {
    if (hits_.empty()) return {};
    auto best = hits_.begin();
    for (auto it = hits_.begin(); it != hits_.end(); ++it)
      if (it->second > best->second) best = it;
    const auto key = mapping::CellKey::Unpack(best->first);
    mapping::MapSource s;
    s.x = (key.x + 0.5) * resolution_;
    s.y = (key.y + 0.5) * resolution_;
    s.level_db = static_cast<double>(best->second);
    return {s};
  }

 private:
  int width_, height_;
  double resolution_;
  std::map<int64_t, int64_t> hits_;
  std::shared_ptr<Hold> hold_;
};

// What the hub sent, parsed; waits are bounded.
class RecordingSink : public ViewerSink {
 public:
  void SendEvent(std::shared_ptr<const std::string> message, Event kind) override {
    v1::ViewerMessage m;
    EXPECT_TRUE(m.ParseFromString(*message));
    EXPECT_EQ(kind == Event::kSnapshot, m.has_snapshot());
    EXPECT_EQ(kind == Event::kSnapshotTile, m.has_layer_delta());
    Keep([&] { events.push_back(m); });
  }
  void SendPatch(std::shared_ptr<const LayerPatch> patch) override {
    Keep([&] { patches.push_back(*patch); });
  }
  void SendLatest(Latest kind, std::shared_ptr<const std::string> message) override {
    v1::ViewerMessage m;
    EXPECT_TRUE(m.ParseFromString(*message));
    Keep([&] { (kind == Latest::kSources ? sources : robots) = m; });
  }
  // Waits until `ready` holds (under the lock), at most 10 s.
  bool WaitFor(const std::function<bool()>& ready) {
    std::unique_lock<std::mutex> lock(mutex);
    return changed.wait_for(lock, std::chrono::seconds(10), ready);
  }
  std::mutex mutex;
  std::condition_variable changed;
  std::vector<v1::ViewerMessage> events;
  std::vector<LayerPatch> patches;
  v1::ViewerMessage sources, robots;

 private:
  void Keep(const std::function<void()>& f) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      f();
    }
    changed.notify_all();
  }
};

class ViewerHubTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("viewer-hub");
    ingest::MapFeedOptions options;
    options.factory = [hold = hold_](const mapping::SiteContext& site) {
      std::vector<std::unique_ptr<mapping::MappingEngine>> engines;
      engines.push_back(std::make_unique<CountEngine>(site.prior_map, hold));
      return engines;
    };
    auto feed = ingest::MapFeed::Start(Open(), options);
    ASSERT_TRUE(feed.ok()) << feed.message();
    feed_ = std::move(feed).value();
    writer_ = std::make_unique<ingest::FrameWriter>(Open());
    writer_->SetCommitListener([f = feed_.get()](int64_t c) { f->Notify(c); });
    ingest_ = std::make_unique<ingest::IngestService>(*writer_, feed_.get());
    ViewerHubOptions hub_options;
    hub_options.flush_interval = std::chrono::milliseconds(20);
    hub_options.engines = {"count"};
    hub_options.default_engine = "count";
    hub_ = std::make_unique<ViewerHub>(Open(), *feed_, hub_options);
    feed_->SetItemListener([h = hub_.get()](const ingest::MapFeed::AppliedItem& item) { h->OnItem(item); });
    // The site: 10 x 10 cells of 1 m, and one session.
    std::promise<int64_t> session;
    writer_->Post([&](storage::Repository& repo) {
      const OccupancyGrid grid(10, 10, 1.0, Eigen::Vector2d(0, 0));
      const auto site = repo.FindOrCreateSite({"lab", ToProto(grid).SerializeAsString(), 1.0, 0, 0, 10, 10}, 1);
      session.set_value(*repo.CreateSession(site->id, *repo.FindOrCreateRobot("r0", 1), 1, ::sonomap::testing::TestHello().SerializeAsString()));
    });
    session_ = session.get_future().get();
  }
  void TearDown() override {
    hold_->closed = false;
    writer_->Stop();
    feed_->Stop();
    feed_->SetItemListener(nullptr);
    hub_->Stop();
    fs::remove_all(dir_);
  }
  std::unique_ptr<storage::Database> Open() {
    auto db = storage::Database::Open((dir_ / "db").string());
    EXPECT_TRUE(db.ok()) << db.message();
    return std::move(db).value();
  }
  // Frames `from`..`to`; the robot stands at (x, 2.5).
  void Frames(int64_t from, int64_t to, double x) {
    std::vector<std::future<void>> done;
    for (int64_t seq = from; seq <= to; ++seq) {
      v1::Frame f = ::sonomap::testing::TestFrame(static_cast<uint64_t>(seq));
      f.mutable_pose()->mutable_pose()->set_x(x);
      f.mutable_pose()->mutable_pose()->set_y(2.5);
      auto p = std::make_shared<std::promise<void>>();
      done.push_back(p->get_future());
      EXPECT_TRUE(writer_->Submit({session_, seq, f.time_unix_ns(), 1'700'000'000'000'000'000 + seq, f.SerializeAsString()},
                                  [p](const Status&, ingest::FrameWriter::Outcome) { p->set_value(); }));
    }
    for (auto& d : done) d.get();
    // And mapped: a snapshot reads the map as its site's lane has applied it.
    std::promise<void> mapped;
    feed_->WhenApplied(feed_->stats().committed, [&] { mapped.set_value(); });
    mapped.get_future().wait();
  }
  static float At(const std::vector<float>& grid, int x, int y) { return grid[static_cast<size_t>(y * 10 + x)]; }

  fs::path dir_;
  std::shared_ptr<CountEngine::Hold> hold_ = std::make_shared<CountEngine::Hold>();
  std::unique_ptr<ingest::MapFeed> feed_;
  std::unique_ptr<ingest::FrameWriter> writer_;
  std::unique_ptr<ingest::IngestService> ingest_;
  std::unique_ptr<ViewerHub> hub_;
  int64_t session_ = 0;
};

TEST_F(ViewerHubTest, SnapshotThenOnlyTheChangedCells) {
  Frames(1, 3, 1.5);  // three frames in cell (1, 2)
  auto viewer = std::make_shared<RecordingSink>();
  hub_->Subscribe(viewer, "lab", "", "");
  ASSERT_TRUE(viewer->WaitFor([&] { return !viewer->events.empty(); }));
  ASSERT_TRUE(viewer->events[0].has_snapshot()) << viewer->events[0].DebugString();
  const auto& snapshot = viewer->events[0].snapshot();
  EXPECT_EQ(snapshot.prior_map().width(), 10u);
  EXPECT_EQ(snapshot.layer().engine(), "count");
  EXPECT_EQ(snapshot.layer().layer(), "count");  // the engine's first
  EXPECT_EQ(snapshot.layer().unit(), "frames");
  EXPECT_EQ(snapshot.layer().colour_range_db(), 0);  // the colour policy: counts from 0 (mapping/colour_policy.h)
  EXPECT_EQ(snapshot.layer().rose_range_db(), mapping::kRoseRangeDb);
  EXPECT_EQ(snapshot.layer().width(), 10u);
  ASSERT_EQ(snapshot.engines_size(), 1);
  EXPECT_EQ(snapshot.engines(0).layers(0), "count");
  // The layer's cells that hold something, and nothing else.
  ASSERT_EQ(snapshot.layer_cells().indices_size(), 1);
  EXPECT_EQ(snapshot.layer_cells().indices(0), 2u * 10 + 1);
  EXPECT_EQ(snapshot.layer_cells().values(0), 3.0f);
  ASSERT_EQ(snapshot.sources().sources_size(), 1);
  EXPECT_DOUBLE_EQ(snapshot.sources().sources(0).x(), 1.5);

  // Two more frames there and two in (4, 2): a delta of exactly those two cells.
  Frames(4, 5, 1.5);
  Frames(6, 7, 4.5);
  ASSERT_TRUE(viewer->WaitFor([&] {
    std::map<uint32_t, float> cells;
    for (const auto& p : viewer->patches)
      for (size_t i = 0; i < p.indices.size(); ++i) cells[p.indices[i]] = p.values[i];
    return cells.size() == 2 && cells[21] == 5.0f && cells[24] == 2.0f && viewer->robots.robots().robots_size() == 1 &&
           viewer->robots.robots().robots(0).pose().x() == 4.5;
  }));
  {
    std::lock_guard<std::mutex> lock(viewer->mutex);
    uint64_t version = snapshot.layer_version();
    for (const auto& p : viewer->patches) {
      EXPECT_EQ(p.engine, "count");
      EXPECT_GT(p.version, version);  // each delta continues from the one before
      version = p.version;
      EXPECT_GE(p.newest_received_unix_ms, 1.7e12);  // when its newest frame arrived
    }
    // The robot's latest pose.
    ASSERT_EQ(viewer->robots.robots().robots_size(), 1);
    EXPECT_EQ(viewer->robots.robots().robots(0).robot(), "r0");
    EXPECT_DOUBLE_EQ(viewer->robots.robots().robots(0).pose().x(), 4.5);
    EXPECT_TRUE(viewer->robots.robots().robots(0).live());
  }
  // A second viewer of the same layer starts from the same state.
  auto second = std::make_shared<RecordingSink>();
  hub_->Subscribe(second, "lab", "count", "count");
  ASSERT_TRUE(second->WaitFor([&] { return !second->events.empty(); }));
  const auto& again = second->events[0].snapshot();
  ASSERT_EQ(again.layer_cells().indices_size(), 2);
  EXPECT_EQ(again.robots().robots(0).trajectory_size(), 2);  // (1.5, 2.5) then (4.5, 2.5)

  // The session's end: an event, and the robot no longer live.
  std::promise<void> closed;
  ingest_->Close(session_, 7, [&](const Status&, int64_t) { closed.set_value(); });
  closed.get_future().get();
  ASSERT_TRUE(viewer->WaitFor([&] {
    return viewer->events.back().has_session() && viewer->events.back().session().ended() &&
           viewer->robots.robots().robots_size() == 1 && !viewer->robots.robots().robots(0).live();
  }));
  EXPECT_EQ(viewer->events.back().session().session_id(), session_);

  // A viewer gone (its session ended) is dropped.
  viewer.reset();
  second.reset();
  Frames(8, 8, 7.5);
  for (int i = 0; i < 200 && hub_->stats().viewers != 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(hub_->stats().viewers, 0u);
}

// A layer with more observed cells than a snapshot carries: the rest come
// in tiles right after it, in order, each at most the tile size, together
// every cell once.
TEST_F(ViewerHubTest, ABigLayerComesInTilesAfterItsSnapshot) {
  Frames(1, 2, 1.5);
  Frames(3, 5, 4.5);
  Frames(6, 6, 7.5);  // three cells: (1, 2) twice, (4, 2) three times, (7, 2) once
  ViewerHubOptions options;
  options.engines = {"count"};
  options.default_engine = "count";
  options.snapshot_tile_cells = 1;
  ViewerHub tiled(Open(), *feed_, options);
  auto viewer = std::make_shared<RecordingSink>();
  tiled.Subscribe(viewer, "lab", "", "");
  ASSERT_TRUE(viewer->WaitFor([&] { return viewer->events.size() >= 3; }));
  std::lock_guard<std::mutex> lock(viewer->mutex);
  ASSERT_EQ(viewer->events.size(), 3u);
  ASSERT_TRUE(viewer->events[0].has_snapshot());
  const auto& snapshot = viewer->events[0].snapshot();
  std::map<uint32_t, float> cells;
  ASSERT_EQ(snapshot.layer_cells().indices_size(), 1);
  cells[snapshot.layer_cells().indices(0)] = snapshot.layer_cells().values(0);
  for (size_t i = 1; i < 3; ++i) {
    ASSERT_TRUE(viewer->events[i].has_layer_delta());
    const auto& tile = viewer->events[i].layer_delta();
    EXPECT_EQ(tile.engine(), "count");
    EXPECT_EQ(tile.layer_version(), snapshot.layer_version());
    ASSERT_EQ(tile.indices_size(), 1);
    EXPECT_TRUE(cells.emplace(tile.indices(0), tile.values(0)).second);  // once each
  }
  EXPECT_EQ(cells, (std::map<uint32_t, float>{{21, 2.0f}, {24, 3.0f}, {27, 1.0f}}));
  tiled.Stop();
}

TEST_F(ViewerHubTest, RefusalsNameWhatWasWrong) {
  const auto refusal = [&](const std::string& site, const std::string& engine, const std::string& layer) {
    auto viewer = std::make_shared<RecordingSink>();
    hub_->Subscribe(viewer, site, engine, layer);
    EXPECT_TRUE(viewer->WaitFor([&] { return !viewer->events.empty(); }));
    std::lock_guard<std::mutex> lock(viewer->mutex);
    if (viewer->events.empty() || !viewer->events[0].has_status()) return std::string("(no status)");
    EXPECT_EQ(viewer->events[0].status().level(), v1::ServerStatus::WARNING);
    return viewer->events[0].status().message();
  };
  EXPECT_EQ(refusal("nowhere", "", ""), "site \"nowhere\": no such site");
  EXPECT_EQ(refusal("lab", "sonar", ""), "engine \"sonar\": expected one of count");
  EXPECT_EQ(refusal("lab", "count", "max"), "layer \"max\": engine count has count");
  EXPECT_EQ(hub_->stats().viewers, 0u);
}

// A viewer that subscribed before its site existed is told so once, then
// gets the site's snapshot when its first frames are mapped, without
// subscribing again.
TEST_F(ViewerHubTest, AViewerWaitingForItsSiteGetsItWhenItAppears) {
  auto viewer = std::make_shared<RecordingSink>();
  hub_->Subscribe(viewer, "later", "", "");
  ASSERT_TRUE(viewer->WaitFor([&] { return !viewer->events.empty(); }));
  {
    std::lock_guard<std::mutex> lock(viewer->mutex);
    ASSERT_TRUE(viewer->events[0].has_status());
    EXPECT_EQ(viewer->events[0].status().message(), "site \"later\": no such site");
  }
  std::promise<int64_t> session;
  writer_->Post([&](storage::Repository& repo) {
    const OccupancyGrid grid(10, 10, 1.0, Eigen::Vector2d(0, 0));
    const auto site = repo.FindOrCreateSite({"later", ToProto(grid).SerializeAsString(), 1.0, 0, 0, 10, 10}, 1);
    session.set_value(*repo.CreateSession(site->id, *repo.FindOrCreateRobot("r9", 1), 1,
                                          ::sonomap::testing::TestHello().SerializeAsString()));
  });
  session_ = session.get_future().get();
  // Frames until the snapshot comes (the hub tries again at most once a second).
  int64_t seq = 1;
  const auto has_snapshot = [&] {
    return std::any_of(viewer->events.begin(), viewer->events.end(), [](const auto& e) { return e.has_snapshot(); });
  };
  for (; seq <= 50; ++seq) {
    Frames(seq, seq, 1.5);
    std::unique_lock<std::mutex> lock(viewer->mutex);
    if (viewer->changed.wait_for(lock, std::chrono::milliseconds(200), has_snapshot)) break;
  }
  EXPECT_LE(seq, 50);
  std::lock_guard<std::mutex> lock(viewer->mutex);
  EXPECT_EQ(std::count_if(viewer->events.begin(), viewer->events.end(), [](const auto& e) { return e.has_status(); }), 1);
}

// Viewers that subscribe while the feed is busy (it cannot reach their
// queries in time) are told so, once each, and get their snapshots when the
// feed answers, without subscribing again: a loaded server's viewers are
// late, never dropped.
TEST_F(ViewerHubTest, ViewersWhoFindTheFeedBusyGetTheirSnapshotsWhenItAnswers) {
  Frames(1, 1, 1.5);
  ViewerHubOptions options;
  options.engines = {"count"};
  options.default_engine = "count";
  options.query_timeout = std::chrono::milliseconds(100);
  ViewerHub hub(Open(), *feed_, options);
  // The feed busy with a frame it cannot finish.
  hold_->closed = true;
  v1::Frame f = ::sonomap::testing::TestFrame(2);
  f.mutable_pose()->mutable_pose()->set_x(4.5);
  f.mutable_pose()->mutable_pose()->set_y(2.5);
  ASSERT_TRUE(writer_->Submit({session_, 2, f.time_unix_ns(), 1'700'000'000'000'000'002, f.SerializeAsString()},
                              [](const Status&, ingest::FrameWriter::Outcome) {}));
  for (int i = 0; i < 1000 && !hold_->waiting; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_TRUE(hold_->waiting);
  std::vector<std::shared_ptr<RecordingSink>> viewers;
  for (int i = 0; i < 3; ++i) {
    viewers.push_back(std::make_shared<RecordingSink>());
    hub.Subscribe(viewers.back(), "lab", "", "");
  }
  for (auto& v : viewers) {
    ASSERT_TRUE(v->WaitFor([&] { return !v->events.empty(); }));
    std::lock_guard<std::mutex> lock(v->mutex);
    ASSERT_TRUE(v->events[0].has_status()) << v->events[0].DebugString();
    EXPECT_EQ(v->events[0].status().level(), v1::ServerStatus::WARNING);
    EXPECT_NE(v->events[0].status().message().find("busy"), std::string::npos) << v->events[0].status().message();
  }
  EXPECT_GE(hub.stats().query_timeouts, 1u);
  hold_->closed = false;
  for (auto& v : viewers) {
    ASSERT_TRUE(v->WaitFor([&] {
      return std::any_of(v->events.begin(), v->events.end(), [](const auto& e) { return e.has_snapshot(); });
    }));
    std::lock_guard<std::mutex> lock(v->mutex);
    EXPECT_EQ(std::count_if(v->events.begin(), v->events.end(), [](const auto& e) { return e.has_status(); }), 1);
    const auto& snapshot = std::find_if(v->events.begin(), v->events.end(), [](const auto& e) { return e.has_snapshot(); })->snapshot();
    EXPECT_EQ(snapshot.layer_cells().indices_size(), 2);  // both frames' cells: the one it was busy with is in
  }
  for (int i = 0; i < 200 && hub.stats().viewers != 3; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(hub.stats().viewers, 3u);  // counted just after the last snapshot is sent
  hub.Stop();
}

}  // namespace
}  // namespace sonomap::live
