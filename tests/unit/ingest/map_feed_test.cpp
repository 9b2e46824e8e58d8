// The mapping feed with a trivial engine of the test's own (hits per cell of
// the robot's position): commit order, SessionClosed after the engines,
// recovery from the stored frames after the feed died between stores, and a
// rebuild, each compared cell for cell with an undisturbed run; and the
// frames' retention, whose archives a rebuild reads back.

#include "server/ingest/map_feed.h"

#include <gtest/gtest.h>

#include <boost/json.hpp>

#include <cmath>
#include <fstream>
#include <future>
#include <map>
#include <sstream>
#include <chrono>
#include <thread>

#include "common/time.h"
#include "wire/map_conversions.h"
#include "server/ingest/frame_retention.h"
#include "server/ingest/frame_writer.h"
#include "server/storage/session_archive.h"
#include "wire/frame_file.h"
#include "server/ingest/ingest_service.h"
#include "tests/builders.h"
#include "tests/test_dir.h"

namespace sonomap::ingest {
namespace {

namespace fs = std::filesystem;

// Counts frames per cell of the robot's position and keeps, as state, the
// order of everything it saw (so any reordering would show).
class HitCountEngine : public mapping::MappingEngine {
 public:
  explicit HitCountEngine(double resolution) : resolution_(resolution) {}
  std::string name() const override { return "hits"; }
  Status AddFrame(const mapping::FrameOrigin& origin, const sensor::Frame& frame, mapping::ChangeSet& changed) override {
    const mapping::CellKey key{static_cast<int32_t>(std::floor(frame.pose.x / resolution_)),
                               static_cast<int32_t>(std::floor(frame.pose.y / resolution_))};
    ++hits_[key.Pack()];
    changed.Touch(key);
    log_ += "f" + std::to_string(origin.session_id) + "." + std::to_string(frame.seq) + " ";
    return OkStatus();
  }
  Status EndSession(int64_t session_id, mapping::ChangeSet&) override {
    log_ += "end" + std::to_string(session_id) + " ";
    return OkStatus();
  }
  std::string CellBytes(mapping::CellKey key) const override {
    const auto it = hits_.find(key.Pack());
    return it == hits_.end() ? "" : std::to_string(it->second);
  }
  Status LoadCell(mapping::CellKey key, std::string_view bytes) override {
    hits_[key.Pack()] = std::stoll(std::string(bytes));
    return OkStatus();
  }
  // What a frame saw: its robot's cell; what a session heard: one "source"
  // whose x is the session and y the frames it had (so the stored
  // snapshots show any loss or doubling).
  void SeenCells(const mapping::FrameOrigin&, const sensor::Frame& frame, mapping::SeenLevels& seen) const override {
    seen.Observe({static_cast<int32_t>(std::floor(frame.pose.x / resolution_)),
                  static_cast<int32_t>(std::floor(frame.pose.y / resolution_))},
                 mapping::kHeardAnything);
  }
  std::vector<mapping::MapSource> SessionSources(int64_t session_id) const override {
    mapping::MapSource s;
    s.x = static_cast<double>(session_id);
    const std::string mark = "f" + std::to_string(session_id) + ".";
    for (size_t at = log_.find(mark); at != std::string::npos; at = log_.find(mark, at + 1)) s.y += 1;
    return {s};
  }
  // The map's one "source": at x, a tenth of the frames applied so far (so
  // the site's source history shows where in the feed's order each state
  // was taken; the site's free 10 m keep it in the fused answer).
  std::vector<mapping::MapSource> MapSources() const override {
    mapping::MapSource s;
    s.y = 0.5;
    for (size_t at = log_.find('f'); at != std::string::npos; at = log_.find('f', at + 1)) s.x += 0.1;
    return {s};
  }
  std::string StateBytes() const override { return log_; }
  Status LoadState(std::string_view bytes) override {
    log_ = std::string(bytes);
    return OkStatus();
  }

 private:
  double resolution_;
  std::map<int64_t, int64_t> hits_;
  std::string log_;
};

// HitCountEngine on a site named "slow" that takes `kSlowFrame` per frame
// (asleep: the cost of a costly engine, without the CPU).
constexpr auto kSlowFrame = std::chrono::milliseconds(20);
class SlowEngine : public HitCountEngine {
 public:
  using HitCountEngine::HitCountEngine;
  Status AddFrame(const mapping::FrameOrigin& origin, const sensor::Frame& frame, mapping::ChangeSet& changed) override {
    std::this_thread::sleep_for(kSlowFrame);
    return HitCountEngine::AddFrame(origin, frame, changed);
  }
};

MapFeedOptions HitCounting() {
  MapFeedOptions o;
  o.factory = [](const mapping::SiteContext& site) {
    std::vector<std::unique_ptr<mapping::MappingEngine>> engines;
    if (site.site == "slow") engines.push_back(std::make_unique<SlowEngine>(site.prior_map.resolution()));
    else engines.push_back(std::make_unique<HitCountEngine>(site.prior_map.resolution()));
    return engines;
  };
  o.read_batch = 16;
  o.persist_every = 8;
  o.source_history_interval_s = 1;  // every 10 frames (TestFrame: 10 Hz)
  return o;
}

class MapFeedTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = ::sonomap::testing::FreshTestDir("feed"); }
  void TearDown() override { fs::remove_all(dir_); }

  std::unique_ptr<storage::Database> Open(const std::string& name) {
    auto db = storage::Database::Open((dir_ / name).string());
    EXPECT_TRUE(db.ok()) << db.message();
    return std::move(db).value();
  }
  // A site with a 1 m grid, and `n` sessions of robots r0, r1, ...
  std::vector<int64_t> MakeSessions(FrameWriter& writer, int n, const std::string& site_name = "lab") {
    std::promise<std::vector<int64_t>> ids;
    writer.Post([&](storage::Repository& repo) {
      OccupancyGrid grid(10, 10, 1.0, Eigen::Vector2d(0, 0), Cell::kFree);
      const std::string map = ToProto(grid).SerializeAsString();
      const auto site = repo.FindOrCreateSite({site_name, map, 1.0, 0, 0, 10, 10}, 1);
      std::vector<int64_t> out;
      for (int i = 0; i < n; ++i) {
        const auto robot = repo.FindOrCreateRobot(site_name + "-r" + std::to_string(i), 1);
        out.push_back(*repo.CreateSession(site->id, *robot, 1, ::sonomap::testing::TestHello().SerializeAsString()));
      }
      ids.set_value(out);
    });
    return ids.get_future().get();
  }
  // Frame `seq` of a session; the robot walks along x, a cell every 3 frames.
  static storage::FrameRow Row(int64_t session, int64_t seq) {
    v1::Frame f = ::sonomap::testing::TestFrame(static_cast<uint64_t>(seq));
    f.mutable_pose()->mutable_pose()->set_x(0.5 + static_cast<double>(seq / 3));
    f.mutable_pose()->mutable_pose()->set_y(0.5 + static_cast<double>(session));
    return {session, seq, f.time_unix_ns(), 0, f.SerializeAsString()};
  }
  static void SubmitAll(FrameWriter& writer, const std::vector<int64_t>& sessions, int64_t from, int64_t to) {
    std::vector<std::future<void>> done;
    for (int64_t seq = from; seq <= to; ++seq)
      for (int64_t s : sessions) {  // interleaved: commit order mixes the sessions
        auto p = std::make_shared<std::promise<void>>();
        done.push_back(p->get_future());
        ASSERT_TRUE(writer.Submit(Row(s, seq), [p](const Status& st, FrameWriter::Outcome) {
          EXPECT_TRUE(st.ok());
          p->set_value();
        }));
      }
    for (auto& d : done) d.get();
  }
  static void Close(IngestService& ingest, int64_t session) {
    std::promise<int64_t> frames;
    ingest.Close(session, 2, [&](const Status& s, int64_t n) {
      EXPECT_TRUE(s.ok()) << s.message();
      frames.set_value(n);
    });
    frames.get_future().get();
  }
  // Every stored cell and state of every engine, as text, for comparison.
  std::string Dump(const std::string& name) {
    auto db = Open(name);
    std::string out;
    auto st = db->Prepare("SELECT engine, watermark, state FROM engine_state ORDER BY site_id, engine");
    while (*st->Step()) out += st->Text(0) + " @" + std::to_string(st->Int(1)) + " " + st->Blob(2) + "\n";
    auto cells = db->Prepare("SELECT engine, cell, data FROM engine_cells ORDER BY site_id, engine, cell");
    while (*cells->Step()) out += cells->Text(0) + " " + std::to_string(cells->Int(1)) + "=" + cells->Blob(2) + "\n";
    auto heard = db->Prepare("SELECT engine, session_id, commit_id, sources FROM session_sources ORDER BY site_id, engine, session_id");
    while (*heard->Step())
      out += "heard " + heard->Text(0) + " s" + std::to_string(heard->Int(1)) + " @" + std::to_string(heard->Int(2)) + " " +
             heard->Text(3) + "\n";
    auto seen = db->Prepare("SELECT engine, session_id, cell FROM session_seen_cells ORDER BY site_id, engine, session_id, cell");
    while (*seen->Step())
      out += "seen " + seen->Text(0) + " s" + std::to_string(seen->Int(1)) + " " + std::to_string(seen->Int(2)) + "\n";
    auto history = db->Prepare("SELECT site_id, commit_id, next_due_ns, sources FROM site_source_history ORDER BY site_id, commit_id");
    while (*history->Step())
      out += "history " + std::to_string(history->Int(0)) + " @" + std::to_string(history->Int(1)) + " due " +
             std::to_string(history->Int(2)) + " " + history->Text(3) + "\n";
    return out;
  }
  // Rebuilds site `site_id` of database `name` with a feed of its own.
  Status RebuildSite(const std::string& name, int64_t site_id) {
    auto feed = MapFeed::Start(Open(name), HitCounting());
    if (!feed.ok()) return feed.status();
    std::promise<Status> rebuilt;
    (*feed)->Rebuild(site_id, [&](const Status& s) { rebuilt.set_value(s); });
    const Status s = rebuilt.get_future().get();
    (*feed)->Stop();
    return s;
  }
  // The undisturbed run: two sessions of 40 frames each, both closed.
  std::string Reference() {
    auto feed = MapFeed::Start(Open("ref.db"), HitCounting());
    EXPECT_TRUE(feed.ok()) << feed.message();
    FrameWriter writer(Open("ref.db"));
    writer.SetCommitListener([f = feed->get()](int64_t c) { f->Notify(c); });
    IngestService ingest(writer, feed->get());
    const auto sessions = MakeSessions(writer, 2);
    SubmitAll(writer, sessions, 1, 40);
    for (int64_t s : sessions) Close(ingest, s);
    writer.Stop();
    (*feed)->Stop();
    return Dump("ref.db");
  }
  fs::path dir_;
};

TEST_F(MapFeedTest, SessionClosedComesAfterTheEnginesAppliedEveryFrame) {
  auto feed = MapFeed::Start(Open("db"), HitCounting());
  ASSERT_TRUE(feed.ok()) << feed.message();
  FrameWriter writer(Open("db"));
  writer.SetCommitListener([f = feed->get()](int64_t c) { f->Notify(c); });
  IngestService ingest(writer, feed->get());
  const auto sessions = MakeSessions(writer, 1);
  SubmitAll(writer, sessions, 1, 30);
  Close(ingest, sessions[0]);
  // When Close answers, the engine has applied and stored every frame and the end.
  const std::string dump = Dump("db");
  EXPECT_NE(dump.find("f1.30 end1 \n"), std::string::npos) << dump;
  EXPECT_NE(dump.find("hits @31 "), std::string::npos) << dump;  // 30 frames + the end
  // What the session heard, kept at its end: its 30 frames; and what it saw.
  EXPECT_NE(dump.find("heard hits s1 @31 [{\"x\":1,\"y\":30,"), std::string::npos) << dump;
  EXPECT_NE(dump.find("seen hits s1 "), std::string::npos) << dump;
  const auto stats = (*feed)->stats();
  EXPECT_EQ(stats.frames_applied, 30u);
  EXPECT_EQ(stats.sessions_ended, 1u);
  EXPECT_EQ(stats.lag(), 0);
  EXPECT_EQ(stats.engine_errors, 0u);
}

TEST_F(MapFeedTest, AfterTheFeedDiesTheStoredFramesBringTheMapBackBitForBit) {
  const std::string reference = Reference();
  {
    // The first half with the feed running, then it dies without storing
    // what it applied last (as a SIGKILL would).
    auto feed = MapFeed::Start(Open("db"), HitCounting());
    FrameWriter writer(Open("db"));
    writer.SetCommitListener([f = feed->get()](int64_t c) { f->Notify(c); });
    const auto sessions = MakeSessions(writer, 2);
    SubmitAll(writer, sessions, 1, 25);
    (*feed)->Stop(/*flush=*/false);
    // Frames keep arriving while no feed runs: they are durable, the map is not.
    writer.SetCommitListener(nullptr);
    SubmitAll(writer, sessions, 26, 33);
    writer.Stop();
  }
  {
    // A new server: the feed catches up from the watermark, then the rest.
    auto feed = MapFeed::Start(Open("db"), HitCounting());
    ASSERT_TRUE(feed.ok()) << feed.message();
    FrameWriter writer(Open("db"));
    writer.SetCommitListener([f = feed->get()](int64_t c) { f->Notify(c); });
    IngestService ingest(writer, feed->get());
    SubmitAll(writer, {1, 2}, 34, 40);
    Close(ingest, 1);
    Close(ingest, 2);
    writer.Stop();
    (*feed)->Stop();
  }
  EXPECT_EQ(Dump("db"), reference);
}

TEST_F(MapFeedTest, ARebuildFromTheStoredFramesGivesTheSameMap) {
  const std::string reference = Reference();
  const Status s = RebuildSite("ref.db", 1);
  EXPECT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(Dump("ref.db"), reference);
  // Session 1 walks along y = 1.5: cell (0, 1) has its frames 1 and 2, cell (1, 1) frames 3 to 5.
  EXPECT_NE(reference.find("\nhits " + std::to_string(mapping::CellKey{0, 1}.Pack()) + "=2\n"), std::string::npos);
  EXPECT_NE(reference.find("\nhits " + std::to_string(mapping::CellKey{1, 1}.Pack()) + "=3\n"), std::string::npos);
}

// The site's sources along its history, for the timeline: one state each
// time the frames' time reaches the next whole second (the test's interval)
// and at each session's end, each with the map as it stood after that item
// (HitCountEngine's source: x = frames applied). The crash and rebuild
// tests above compare these rows too.
TEST_F(MapFeedTest, TheSitesSourcesAreKeptAlongItsHistoryByFrameTime) {
  const std::string reference = Reference();
  std::vector<std::pair<std::string, double>> rows;  // "@commit", the source's x
  std::istringstream lines(reference);
  for (std::string line; std::getline(lines, line);)
    if (line.rfind("history 1 ", 0) == 0) {
      const auto sources = boost::json::parse(line.substr(line.find(" [") + 1)).as_array();
      ASSERT_EQ(sources.size(), 1u) << line;
      rows.emplace_back(line.substr(10, line.find(" due ") - 10), sources[0].at("x").to_number<double>());
    }
  // Frames at 10 Hz from a whole second, two sessions interleaved: frame k
  // of session 1 is item 2k - 1. The first frame opens the history; frames
  // 10, 20, 30, 40 reach the next seconds; the two ends (items 81, 82).
  const std::vector<std::pair<std::string, int>> expected = {{"@1", 1},   {"@19", 19}, {"@39", 39}, {"@59", 59},
                                                             {"@79", 79}, {"@81", 80}, {"@82", 80}};
  ASSERT_EQ(rows.size(), expected.size()) << reference;
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i].first, expected[i].first);
    EXPECT_NEAR(rows[i].second, 0.1 * expected[i].second, 1e-3) << rows[i].first;
  }
}

// Each site maps on a lane of its own: a site whose frames are costly (or
// flood in) falls behind alone, and another site's session still closes at
// once (before, one feed thread served every site in commit order, and a
// robot's SessionClosed waited for every other site's backlog).
TEST_F(MapFeedTest, OneSitesCostlyFramesDoNotDelayAnotherSite) {
  auto feed = MapFeed::Start(Open("db"), HitCounting());
  ASSERT_TRUE(feed.ok()) << feed.message();
  FrameWriter writer(Open("db"));
  writer.SetCommitListener([f = feed->get()](int64_t c) { f->Notify(c); });
  IngestService ingest(writer, feed->get());
  const auto slow = MakeSessions(writer, 1, "slow");
  const auto lab = MakeSessions(writer, 1, "lab");
  SubmitAll(writer, slow, 1, 300);  // 300 x 20 ms: six seconds of mapping, at the least
  SubmitAll(writer, lab, 1, 10);
  Close(ingest, lab[0]);
  // The lab's session is mapped and stored while the slow site is still
  // behind. By id (slow is site 1, lab site 2): a lane learns its site's
  // name on its own thread, which on a loaded machine may not have run yet.
  bool slow_behind = false, lab_behind = true;
  for (const auto& site : (*feed)->site_stats()) {
    if (site.site_id == 1) slow_behind = site.behind;
    if (site.site_id == 2) lab_behind = site.behind;
  }
  EXPECT_TRUE(slow_behind);
  EXPECT_FALSE(lab_behind);
  EXPECT_NE(Dump("db").find("f2.10 end2 \n"), std::string::npos);
  writer.Stop();
  (*feed)->Stop(/*flush=*/false);
}

// A frame stored before a rule existed (here: a NaN band, written past the
// server's checks) is not mapped: counted as an engine error, logged once
// per session. A site whose engines took such frames in (as a server before
// the rule did) is repaired by a rebuild.
TEST_F(MapFeedTest, StoredFramesThatBreakTheRulesAreNotMappedAndARebuildRepairsTheSite) {
  const std::string reference = Reference();
  {
    auto feed = MapFeed::Start(Open("db"), HitCounting());
    FrameWriter writer(Open("db"));
    writer.SetCommitListener([f = feed->get()](int64_t c) { f->Notify(c); });
    IngestService ingest(writer, feed->get());
    const auto sessions = MakeSessions(writer, 2);
    SubmitAll(writer, sessions, 1, 40);
    // Session 1's frames 41 and 42, with a NaN band: not part of the reference.
    for (int64_t seq : {41, 42}) {
      v1::Frame f = ::sonomap::testing::TestFrame(static_cast<uint64_t>(seq));
      f.mutable_audio_scans(0)->set_band_min_hz(std::nan(""));
      std::promise<void> stored;
      ASSERT_TRUE(writer.Submit({sessions[0], seq, f.time_unix_ns(), 0, f.SerializeAsString()},
                                [&](const Status&, FrameWriter::Outcome) { stored.set_value(); }));
      stored.get_future().get();
    }
    for (int64_t s : sessions) Close(ingest, s);
    EXPECT_EQ((*feed)->stats().engine_errors, 2u);
    writer.Stop();
    (*feed)->Stop();
  }
  std::string dump = Dump("db");
  EXPECT_EQ(dump.find("f1.41"), std::string::npos) << dump;
  // As an older server would have left it: the engine's state holds the bad frames.
  {
    auto db = Open("db");
    ASSERT_TRUE(db->Exec("UPDATE engine_state SET state = state || 'f1.41 f1.42 '").ok());
  }
  const Status s = RebuildSite("db", 1);
  EXPECT_TRUE(s.ok()) << s.message();
  dump = Dump("db");
  EXPECT_EQ(dump.find("f1.41"), std::string::npos) << dump;
  // Every cell as in the undisturbed run (the watermarks differ by the two frames' commit ids).
  const auto cells = [](const std::string& text) {
    std::string out;
    std::istringstream lines(text);
    for (std::string line; std::getline(lines, line);)
      if (line.rfind("hits ", 0) == 0 && line.find(" @") == std::string::npos) out += line + "\n";
    return out;
  };
  EXPECT_FALSE(cells(reference).empty());
  EXPECT_EQ(cells(dump), cells(reference));
}

// Stop cancels a rebuild in progress within a frame's time: the server's
// shutdown is not held by a long rebuild. The site is mapped again from its
// frames at the next start.
TEST_F(MapFeedTest, StopCancelsARebuildAndTheNextStartMapsTheSiteAgain) {
  {
    auto feed = MapFeed::Start(Open("db"), HitCounting());
    FrameWriter writer(Open("db"));
    writer.SetCommitListener([f = feed->get()](int64_t c) { f->Notify(c); });
    IngestService ingest(writer, feed->get());
    const auto slow = MakeSessions(writer, 1, "slow");
    SubmitAll(writer, slow, 1, 100);
    Close(ingest, slow[0]);
    writer.Stop();
    std::promise<Status> rebuilt;
    std::promise<void> started;
    bool once = false;
    (*feed)->Rebuild({1, std::nullopt, [&](double) { if (!once) { once = true; started.set_value(); } },
                      [&](const Status& s) { rebuilt.set_value(s); }});
    started.get_future().get();
    (*feed)->Stop();  // 100 frames would take two seconds and more
    const Status s = rebuilt.get_future().get();
    EXPECT_EQ(s.message(), "cancelled: the server is stopping");
  }
  auto feed = MapFeed::Start(Open("db"), HitCounting());
  ASSERT_TRUE(feed.ok());
  std::promise<void> mapped;
  (*feed)->WhenApplied((*feed)->stats().committed, [&] { mapped.set_value(); });
  mapped.get_future().get();
  (*feed)->Stop();
  const std::string dump = Dump("db");
  EXPECT_NE(dump.find("f1.100 end1 \n"), std::string::npos) << dump;
}

// The retention (frame_retention.h): two closed sessions, their frames
// interleaved in commit order with a third one's that stays open, go to
// their archives and leave the table; the maps stay as they were; a rebuild
// reads the archived frames back in their places among the open session's
// (the engine's state is the order of everything it saw), and one that
// finds an archive gone is refused before anything changes.
TEST_F(MapFeedTest, ArchivedSessionsLeaveTheTableAndARebuildReadsThemBackInTheirPlaces) {
  const fs::path archive = dir_ / "archive";
  std::vector<int64_t> sessions;
  {
    auto feed = MapFeed::Start(Open("db"), HitCounting());
    ASSERT_TRUE(feed.ok()) << feed.message();
    FrameWriter writer(Open("db"));
    writer.SetCommitListener([f = feed->get()](int64_t c) { f->Notify(c); });
    IngestService ingest(writer, feed->get());
    sessions = MakeSessions(writer, 3);
    SubmitAll(writer, sessions, 1, 40);
    Close(ingest, sessions[0]);
    Close(ingest, sessions[1]);
    writer.Stop();
    (*feed)->Stop();
  }
  const std::string mapped = Dump("db");
  const auto page_count = [&] {
    auto db = Open("db");
    auto st = db->Prepare("PRAGMA page_count");
    EXPECT_TRUE(*st->Step());
    return st->Int(0);
  };
  const int64_t pages_before = page_count();

  FrameRetentionOptions options;
  options.keep_s = 3600;
  options.archive_dir = archive.string();
  options.delete_batch = 7;  // several batches a session
  options.vacuum_pages = 2;  // several steps
  bool maps_ready = false;
  options.mapped = [&](int64_t, int64_t) { return maps_ready; };
  int64_t now_ns = 0;  // an hour and a second after the frames were last heard from
  {
    auto db = Open("db");
    auto st = db->Prepare("SELECT MAX(last_activity_ns) FROM sessions");
    ASSERT_TRUE(*st->Step());
    now_ns = st->Int(0) + 3601'000'000'000LL;
  }
  options.now_ns = [&] { return now_ns; };
  auto retention = FrameRetention::Start((dir_ / "db").string(), options, /*start_thread=*/false);
  ASSERT_TRUE(retention.ok()) << retention.message();
  // Not before the site's engines have stored them.
  ASSERT_TRUE((*retention)->RunOnce().ok());
  EXPECT_EQ((*retention)->stats().sessions_archived, 0u);
  EXPECT_EQ((*retention)->stats().waiting_for_maps, 2u);
  maps_ready = true;
  const Status ran = (*retention)->RunOnce();
  ASSERT_TRUE(ran.ok()) << ran.message();
  const auto stats = (*retention)->stats();
  EXPECT_EQ(stats.sessions_archived, 2u);
  EXPECT_EQ(stats.frames_archived, 80u);
  EXPECT_EQ(stats.frames_deleted, 80u);
  EXPECT_EQ(stats.errors, 0u);
  {
    auto db = Open("db");
    storage::Repository repo(*db);
    auto st = db->Prepare("SELECT session_id, COUNT(*) FROM frames GROUP BY session_id");
    ASSERT_TRUE(*st->Step());
    EXPECT_EQ(st->Int(0), sessions[2]);  // only the open session's frames stay
    EXPECT_EQ(st->Int(1), 40);
    EXPECT_FALSE(*st->Step());
    // The sessions keep their records, counted from their archives.
    const auto listed = repo.ListSessions("lab");
    ASSERT_TRUE(listed.ok());
    ASSERT_EQ(listed->size(), 3u);
    for (size_t i = 0; i < 3; ++i) {
      EXPECT_EQ((*listed)[i].frame_count, 40);
      EXPECT_EQ((*listed)[i].last_seq, 40);
      EXPECT_EQ((*listed)[i].archived, i < 2);
    }
    // The freed pages went back to the file system (a new database is
    // made with auto_vacuum=INCREMENTAL).
    auto free_pages = db->Prepare("PRAGMA freelist_count");
    ASSERT_TRUE(*free_pages->Step());
    EXPECT_EQ(free_pages->Int(0), 0);
  }
  EXPECT_LT(page_count(), pages_before);
  EXPECT_GT(stats.pages_freed, 0u);
  // Each archive is a frames file any reader takes: the session's 40 frames.
  for (int i = 0; i < 2; ++i) {
    const fs::path file = archive / "lab" / ("session-" + std::to_string(sessions[i]) + ".frames.zst");
    auto read = wire::FrameFileSession::Open(file.string());
    ASSERT_TRUE(read.ok()) << read.message();
    v1::Frame frame;
    int64_t n = 0;
    while (true) {
      auto more = (*read)->Next(frame);
      ASSERT_TRUE(more.ok()) << more.message();
      if (!*more) break;
      EXPECT_EQ(frame.SerializeAsString(), Row(sessions[i], ++n).payload);
    }
    EXPECT_EQ(n, 40);
  }
  // A second pass finds nothing more to do.
  ASSERT_TRUE((*retention)->RunOnce().ok());
  EXPECT_EQ((*retention)->stats().sessions_archived, 2u);
  (*retention)->Stop();

  EXPECT_EQ(Dump("db"), mapped);  // the maps stay
  MapFeedOptions with_archive = HitCounting();
  with_archive.archive_dir = archive.string();
  // A rebuild of the site by a feed that reads the archives: how it ended.
  const auto rebuild = [&] {
    auto feed = MapFeed::Start(Open("db"), with_archive);
    if (!feed.ok()) return feed.status();
    std::promise<Status> rebuilt;
    (*feed)->Rebuild(1, [&](const Status& s) { rebuilt.set_value(s); });
    const Status s = rebuilt.get_future().get();
    (*feed)->Stop();
    return s;
  };
  const Status first = rebuild();
  EXPECT_TRUE(first.ok()) << first.message();
  EXPECT_EQ(Dump("db"), mapped);  // every frame again, each in its place
  // An archive damaged (one byte, the same size), then gone: refused, naming
  // it and why, the maps unchanged.
  const fs::path gone = archive / "lab" / ("session-" + std::to_string(sessions[1]) + ".frames.zst");
  {
    std::fstream file(gone, std::ios::in | std::ios::out | std::ios::binary);
    file.seekg(40);
    const char byte = static_cast<char>(file.get());
    file.seekp(40);
    file.put(static_cast<char>(byte ^ 0x20));
  }
  const Status damaged = rebuild();
  EXPECT_FALSE(damaged.ok());
  EXPECT_NE(damaged.message().find("holds other bytes than it was written with"), std::string::npos) << damaged.message();
  EXPECT_EQ(Dump("db"), mapped);
  fs::remove(gone);
  const Status missing = rebuild();
  EXPECT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find(gone.string()), std::string::npos) << missing.message();
  EXPECT_NE(missing.message().find("the maps are unchanged"), std::string::npos) << missing.message();
  EXPECT_EQ(Dump("db"), mapped);
}

// A stop between an archive's record and its last deleted row: the table's
// rows are not read twice (the feed leaves them out), and the next pass
// deletes them; a stop before the record: the file is made again.
TEST_F(MapFeedTest, AnArchivedSessionsRowsLeftByAStopAreNotFedAndTheNextPassDeletesThem) {
  std::vector<int64_t> sessions;
  {
    FrameWriter writer(Open("db"));
    IngestService ingest(writer, nullptr);
    sessions = MakeSessions(writer, 2);
    SubmitAll(writer, sessions, 1, 5);
    Close(ingest, sessions[0]);
    writer.Stop();
  }
  auto db = Open("db");
  storage::Repository repo(*db);
  const auto session = repo.GetSession(sessions[0]);
  ASSERT_TRUE(session.ok() && *session);
  // A file there that is not this session's archive is not replaced (two
  // servers sharing an archive folder); this session's own, written before
  // a stop and not recorded, is.
  const fs::path target = dir_ / "archive" / storage::ArchivePath("lab", sessions[0]);
  fs::create_directories(target.parent_path());
  std::ofstream(target) << "another server's file";
  const auto refused = storage::WriteSessionArchive(repo, **session, (dir_ / "archive").string(), 1);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("is not this session's archive"), std::string::npos) << refused.message();
  fs::remove(target);
  ASSERT_TRUE(storage::WriteSessionArchive(repo, **session, (dir_ / "archive").string(), 1).ok());  // not recorded: a stop
  auto archive = storage::WriteSessionArchive(repo, **session, (dir_ / "archive").string(), 1);
  ASSERT_TRUE(archive.ok()) << archive.message();
  EXPECT_EQ(archive->frame_count, 5);
  ASSERT_TRUE(repo.AddSessionArchive(*archive).ok());
  const auto fed = repo.FeedAfter(0, 100, 1);
  ASSERT_TRUE(fed.ok());
  for (const auto& item : *fed) EXPECT_TRUE(item.end || item.session_id == sessions[1]) << item.session_id;
  // Read back from the archive in their places: ten frames and the end, in commit order.
  storage::SiteFeed site_feed(repo, (dir_ / "archive").string(), 1);
  const auto all = site_feed.After(0, 100);
  ASSERT_TRUE(all.ok()) << all.message();
  ASSERT_EQ(all->size(), 11u);
  for (size_t i = 1; i < all->size(); ++i) EXPECT_LT((*all)[i - 1].commit_id, (*all)[i].commit_id);
  // In pages of three, the same items.
  storage::SiteFeed paged(repo, (dir_ / "archive").string(), 1);
  std::vector<int64_t> commits;
  for (int64_t after = 0;;) {
    const auto page = paged.After(after, 3);
    ASSERT_TRUE(page.ok()) << page.message();
    if (page->empty()) break;
    for (const auto& item : *page) commits.push_back(item.commit_id);
    after = page->back().commit_id;
  }
  ASSERT_EQ(commits.size(), all->size());
  for (size_t i = 0; i < commits.size(); ++i) EXPECT_EQ(commits[i], (*all)[i].commit_id);

  FrameRetentionOptions options;
  options.keep_s = 0;  // forever: the pass only finishes what was begun
  options.archive_dir = (dir_ / "archive").string();
  auto retention = FrameRetention::Start((dir_ / "db").string(), options, false);
  ASSERT_TRUE(retention.ok());
  ASSERT_TRUE((*retention)->RunOnce().ok());
  EXPECT_EQ((*retention)->stats().frames_deleted, 5u);
  EXPECT_EQ((*retention)->stats().sessions_archived, 0u);
  auto left = db->Prepare("SELECT COUNT(*) FROM frames");
  ASSERT_TRUE(*left->Step());
  EXPECT_EQ(left->Int(0), 5);
}

// An archive that cannot be written (its folder cannot be made: a file is
// in the way) keeps the session's frames, is counted, and is tried again an
// hour later, not at every pass.
TEST_F(MapFeedTest, AnArchiveThatCannotBeWrittenKeepsTheFramesAndIsTriedAgainLater) {
  {
    FrameWriter writer(Open("db"));
    IngestService ingest(writer, nullptr);
    const auto sessions = MakeSessions(writer, 1);
    SubmitAll(writer, sessions, 1, 5);
    Close(ingest, sessions[0]);
    writer.Stop();
  }
  std::ofstream(dir_ / "not-a-folder") << "a file";
  FrameRetentionOptions options;
  options.keep_s = 1;
  options.archive_dir = (dir_ / "not-a-folder" / "archive").string();
  int64_t now_ns = ToUnixNanos(UnixClock::now()) + 10'000'000'000LL;
  options.now_ns = [&] { return now_ns; };
  auto retention = FrameRetention::Start((dir_ / "db").string(), options, false);
  ASSERT_TRUE(retention.ok());
  ASSERT_TRUE((*retention)->RunOnce().ok());
  ASSERT_TRUE((*retention)->RunOnce().ok());
  EXPECT_EQ((*retention)->stats().errors, 1u);
  EXPECT_EQ((*retention)->stats().sessions_archived, 0u);
  now_ns += 3601'000'000'000LL;
  ASSERT_TRUE((*retention)->RunOnce().ok());
  EXPECT_EQ((*retention)->stats().errors, 2u);
  auto db = Open("db");
  auto left = db->Prepare("SELECT COUNT(*) FROM frames");
  ASSERT_TRUE(*left->Step());
  EXPECT_EQ(left->Int(0), 5);
}

TEST(FrameRetentionTest, DurationsAndSiteRetentionsParseOrNameTheBadPart) {
  EXPECT_EQ(*ParseRetention("30d"), 30 * 86400.0);
  EXPECT_EQ(*ParseRetention("12h"), 12 * 3600.0);
  EXPECT_EQ(*ParseRetention("90m"), 5400.0);
  EXPECT_EQ(*ParseRetention("45s"), 45.0);
  EXPECT_EQ(*ParseRetention("0"), 0.0);
  for (const char* bad : {"", "30", "d", "-1d", "1.5d", "30 d", "0d", "30w"}) {
    const auto parsed = ParseRetention(bad);
    EXPECT_FALSE(parsed.ok()) << bad;
    EXPECT_NE(parsed.message().find(std::string("got \"") + bad + "\""), std::string::npos) << parsed.message();
  }
  const auto sites = ParseSiteRetentions("lab=7d,hall-2=0");
  ASSERT_TRUE(sites.ok()) << sites.message();
  EXPECT_EQ(sites->at("lab"), 7 * 86400.0);
  EXPECT_EQ(sites->at("hall-2"), 0.0);
  EXPECT_NE(ParseSiteRetentions("lab=7d,../x=1d").message().find("\"../x=1d\""), std::string::npos);
  EXPECT_NE(ParseSiteRetentions("lab=7x").message().find("site lab: "), std::string::npos);
}

}  // namespace
}  // namespace sonomap::ingest
