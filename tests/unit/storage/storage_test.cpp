#include <gtest/gtest.h>

#include "tests/test_dir.h"

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>
#include <tuple>
#include <utility>

#include "common/sha256.h"
#include "server/storage/repository.h"

namespace sonomap::storage {
namespace {

namespace fs = std::filesystem;

class StorageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("db");
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path() const { return (dir_ / "sonomap.db").string(); }
  std::unique_ptr<Database> OpenOrDie(const std::vector<Migration>& m = EmbeddedMigrations()) {
    auto db = Database::Open(Path(), {}, m);
    EXPECT_TRUE(db.ok()) << db.message();
    return db.ok() ? std::move(db).value() : nullptr;
  }
  fs::path dir_;
};

NewSite Site(const std::string& name, const std::string& map) { return {name, map, 0.05, -1, -1, 10, 20}; }

// A site "lab", a robot "r1" and a session of it: {site id, session id}, or
// {0, 0} with the test failed.
std::pair<int64_t, int64_t> LabSession(Repository& repo) {
  auto site = repo.FindOrCreateSite(Site("lab", "map-bytes"), 1);
  auto robot = repo.FindOrCreateRobot("r1", 1);
  if (!site.ok() || !robot.ok()) {
    ADD_FAILURE() << site.message() << robot.message();
    return {0, 0};
  }
  auto session = repo.CreateSession(site->id, *robot, 100, "hello");
  if (!session.ok()) {
    ADD_FAILURE() << session.message();
    return {0, 0};
  }
  return {site->id, *session};
}

// A version-1 database with frames and a closed session upgrades: every
// frame gets a commit_id in arrival order and the session's end comes after
// its frames, so the mapping feed can replay the old history.
TEST_F(StorageTest, MigrationTwoOrdersTheFramesOfAnOlderDatabase) {
  const std::vector<Migration> first_only = {EmbeddedMigrations().front()};
  {
    auto db = OpenOrDie(first_only);
    ASSERT_TRUE(db->Exec("INSERT INTO sites VALUES (1, 'lab', 'x', 0.05, 0, 0, 1, 1, x'00', 1);"
                            "INSERT INTO robots VALUES (1, 'r1', 1);"
                            "INSERT INTO sessions VALUES (1, 1, 1, 1, 9, 'closed', x'00');"
                            "INSERT INTO frames VALUES (1, 2, 2, 20, x'00'), (1, 1, 1, 10, x'00');").ok());
  }
  auto db = OpenOrDie();
  Repository repo(*db);
  const auto feed = repo.FeedAfter(0, 10);
  ASSERT_TRUE(feed.ok()) << feed.message();
  ASSERT_EQ(feed->size(), 3u);
  EXPECT_EQ((*feed)[0].seq, 1);
  EXPECT_EQ((*feed)[1].seq, 2);
  EXPECT_TRUE((*feed)[2].end);
  EXPECT_EQ(*repo.LastCommitId(), (*feed)[2].commit_id);
}

TEST_F(StorageTest, AnotherApplicationsDatabaseIsRefusedUntouched) {
  {
    auto other = sqlite::Connection::Open(Path());
    ASSERT_TRUE(other.ok());
    ASSERT_TRUE((*other)->Exec("CREATE TABLE invoices (id INTEGER)").ok());
  }
  auto db = Database::Open(Path());
  ASSERT_FALSE(db.ok());
  EXPECT_EQ(db.message(), Path() + ": not a Sonomap database (it has 1 tables and no schema_migrations); refusing to change it");
  auto other = sqlite::Connection::Open(Path());
  auto st = (*other)->Prepare("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table'");
  ASSERT_TRUE(*st->Step());
  EXPECT_EQ(st->Int(0), 1);  // nothing added
}

// A connection that finds the write lock taken waits for it, trying again
// until its busy timeout (sqlite.cpp), then gives up with SQLite's error.
TEST_F(StorageTest, AWriterWaitsForTheLockAndGivesUpAfterItsTimeout) {
  sqlite::Options patient;
  patient.busy_timeout_ms = 20000;
  auto holder = sqlite::Connection::Open(Path(), patient);
  auto waiter = sqlite::Connection::Open(Path(), patient);
  ASSERT_TRUE(holder.ok() && waiter.ok());
  ASSERT_TRUE((*holder)->Exec("CREATE TABLE t (x INTEGER)").ok());
  // Released while the other waits: it gets the lock.
  ASSERT_TRUE((*holder)->Exec("BEGIN IMMEDIATE").ok());
  std::thread release([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    EXPECT_TRUE((*holder)->Exec("INSERT INTO t VALUES (1)").ok());
    EXPECT_TRUE((*holder)->Exec("COMMIT").ok());
  });
  const Status waited = (*waiter)->Exec("BEGIN IMMEDIATE");
  release.join();
  ASSERT_TRUE(waited.ok()) << waited.message();
  ASSERT_TRUE((*waiter)->Exec("INSERT INTO t VALUES (2)").ok());
  ASSERT_TRUE((*waiter)->Exec("COMMIT").ok());
  // Never released: it gives up, no sooner than its timeout.
  sqlite::Options hasty;
  hasty.busy_timeout_ms = 300;
  auto quick = sqlite::Connection::Open(Path(), hasty);
  ASSERT_TRUE(quick.ok());
  ASSERT_TRUE((*holder)->Exec("BEGIN IMMEDIATE").ok());
  const auto start = std::chrono::steady_clock::now();
  const Status refused = (*quick)->Exec("BEGIN IMMEDIATE");
  const auto waited_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  EXPECT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("locked"), std::string::npos) << refused.message();
  EXPECT_GE(waited_ms, 300.0);
  ASSERT_TRUE((*holder)->Exec("COMMIT").ok());
  auto count = (*quick)->Prepare("SELECT COUNT(*) FROM t");
  ASSERT_TRUE(count.ok() && *count->Step());
  EXPECT_EQ(count->Int(0), 2);
}

TEST_F(StorageTest, AReadOnlyDatabaseIsRefusedAtOpen) {
  { OpenOrDie(); }
  namespace fs = std::filesystem;
  fs::permissions(Path(), fs::perms::owner_read | fs::perms::group_read | fs::perms::others_read);
  fs::permissions(dir_, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec | fs::perms::others_read |
                            fs::perms::others_exec);
  // Root may write any file: open it as "nobody" in a child process then.
  const pid_t pid = ::geteuid() == 0 ? ::fork() : 0;
  if (pid == 0) {
    if (::geteuid() == 0 && (::setgid(65534) != 0 || ::setuid(65534) != 0)) ::_exit(3);
    auto db = Database::Open(Path());
    const bool refused = !db.ok() && db.message().find("the database is read-only") != std::string::npos;
    if (::getpid() != ::getppid() && pid == 0 && ::geteuid() == 65534) ::_exit(refused ? 0 : 1);
    EXPECT_TRUE(refused) << (db.ok() ? "opened" : db.message());
    return;
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "3: cannot become nobody; 1: the read-only database was not refused";
}

TEST_F(StorageTest, CreatesTheSchemaFromTheEmbeddedMigrations) {
  ASSERT_FALSE(EmbeddedMigrations().empty());
  EXPECT_EQ(EmbeddedMigrations().front().name, "0001_initial.sql");
  auto db = OpenOrDie();
  EXPECT_EQ(db->schema_version(), EmbeddedMigrations().back().version);
  auto st = db->Prepare("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name IN "
                        "('sites', 'robots', 'sessions', 'frames', 'sources', 'engine_state', 'engine_cells')");
  ASSERT_TRUE(st.ok());
  ASSERT_TRUE(*st->Step());
  EXPECT_EQ(st->Int(0), 7);
  auto mode = db->Prepare("PRAGMA journal_mode");
  ASSERT_TRUE(*mode->Step());
  EXPECT_EQ(mode->Text(0), "wal");
}

TEST_F(StorageTest, FramesAreStoredOnceAndSurviveReopening) {
  int64_t session = 0;
  {
    auto db = OpenOrDie();
    Repository repo(*db);
    session = LabSession(repo).second;
    ASSERT_NE(session, 0);
    std::vector<FrameRow> batch;
    for (int64_t seq = 1; seq <= 50; ++seq) batch.push_back({session, seq, seq * 100'000'000, 5, "frame"});
    EXPECT_EQ(*repo.InsertFrames(batch), 50);
    // The same frames again, and some new: only the new ones count.
    for (int64_t seq = 51; seq <= 60; ++seq) batch.push_back({session, seq, seq * 100'000'000, 5, "frame"});
    EXPECT_EQ(*repo.InsertFrames(batch), 10);
    EXPECT_EQ(*repo.LastSeq(session), 60);
  }
  auto db = OpenOrDie();
  Repository repo(*db);
  auto record = repo.GetSession(session);
  ASSERT_TRUE(record.ok());
  ASSERT_TRUE(record->has_value());
  EXPECT_EQ((*record)->frame_count, 60);
  EXPECT_EQ((*record)->status, "open");
  EXPECT_EQ((*record)->site, "lab");
  EXPECT_EQ((*record)->robot, "r1");
  ASSERT_TRUE(repo.CloseSession(session, 999).ok());
  const auto sessions = repo.ListSessions("lab");
  ASSERT_TRUE(sessions.ok());
  ASSERT_EQ(sessions->size(), 1u);
  EXPECT_EQ((*sessions)[0].status, "closed");
  EXPECT_EQ((*sessions)[0].ended_at_ns, 999);
  const auto frames = repo.Frames(session, 55);
  ASSERT_TRUE(frames.ok());
  ASSERT_EQ(frames->size(), 5u);
  EXPECT_EQ(frames->front().seq, 56);
  EXPECT_FALSE(repo.CloseSession(12345, 1).ok());
}

// Frames are stored compressed (migration 0007) and read back as they came,
// beside rows stored before it (payload_codec 0); a resend is compared as
// the frame's bytes; a stored payload that does not decompress is an error
// that names it, not a frame.
TEST_F(StorageTest, FramesAreStoredCompressedAndReadBackAsTheyCame) {
  auto db = OpenOrDie();
  Repository repo(*db);
  const int64_t session = LabSession(repo).second;
  ASSERT_NE(session, 0);
  // A frame-like payload: a smooth scan's bytes repeat, as a real frame's do.
  std::string payload;
  for (int i = 0; i < 4000; ++i) payload.push_back(static_cast<char>((i * 7 / 13) % 64));
  std::vector<FrameRow> batch = {{session, 1, 100, 5, payload}, {session, 2, 200, 5, payload + "x"}};
  ASSERT_EQ(*repo.InsertFrames(batch), 2);
  ASSERT_TRUE(db->Exec("INSERT INTO frames (session_id, seq, time_unix_ns, received_at_ns, payload, commit_id) "
                       "VALUES (" + std::to_string(session) + ", 3, 300, 5, x'0801', 99)").ok());
  auto st = db->Prepare("SELECT length(payload), payload_codec FROM frames WHERE seq = 1");
  ASSERT_TRUE(st.ok() && *st->Step());
  EXPECT_EQ(st->Int(1), 1);
  EXPECT_LT(st->Int(0), 1000) << "stored compressed";
  const auto frames = repo.Frames(session, 0);
  ASSERT_TRUE(frames.ok()) << frames.message();
  ASSERT_EQ(frames->size(), 3u);
  EXPECT_EQ((*frames)[0].payload, payload);
  EXPECT_EQ((*frames)[1].payload, payload + "x");
  EXPECT_EQ((*frames)[2].payload, std::string("\x08\x01"));
  const auto feed = repo.FeedAfter(0, 10);
  ASSERT_TRUE(feed.ok()) << feed.message();
  ASSERT_EQ(feed->size(), 3u);
  EXPECT_EQ((*feed)[0].payload, payload);

  std::vector<Repository::FrameOutcome> outcomes;
  std::vector<FrameRow> again = {{session, 1, 100, 6, payload}, {session, 2, 200, 6, payload}};
  ASSERT_EQ(*repo.InsertFrames(again, &outcomes), 0);
  ASSERT_EQ(outcomes.size(), 2u);
  EXPECT_EQ(outcomes[0], Repository::FrameOutcome::kDuplicate);
  EXPECT_EQ(outcomes[1], Repository::FrameOutcome::kConflict);

  ASSERT_TRUE(db->Exec("UPDATE frames SET payload = x'28b52ffd00' WHERE seq = 2").ok());
  const auto broken = repo.Frames(session, 0);
  ASSERT_FALSE(broken.ok());
  EXPECT_NE(broken.message().find("stored frame"), std::string::npos) << broken.message();
}

// A seen block keeps its least level over every write (the feed writes a
// block again when a look is more sensitive); a look that could not tell a
// level (NULL, as rows stored before levels were) stays one; and a database
// of schema 4, whose rows have no level, reads them so after its upgrade.
TEST_F(StorageTest, SeenCellsKeepTheirLeastLevel) {
  std::vector<Migration> v4(EmbeddedMigrations().begin(), EmbeddedMigrations().begin() + 4);
  ASSERT_EQ(v4.back().name, "0004_session_maps.sql");
  int64_t site_id = 0, session = 0;
  {
    auto db = OpenOrDie(v4);
    Repository repo(*db);
    std::tie(site_id, session) = LabSession(repo);
    ASSERT_NE(session, 0);
    ASSERT_TRUE(db->Exec("INSERT INTO session_seen_cells VALUES (" + std::to_string(site_id) + ", 'intensity', " +
                         std::to_string(session) + ", 9)")
                    .ok());
  }
  auto db = OpenOrDie();
  Repository repo(*db);
  ASSERT_TRUE(repo.AddSeenCells(site_id, "intensity", session, {{1, 50.0}, {2, 40.0}, {3, std::nullopt}}).ok());
  ASSERT_TRUE(repo.AddSeenCells(site_id, "intensity", session, {{1, 45.0}, {2, 44.0}, {3, 30.0}, {9, 20.0}}).ok());
  const auto cells = repo.SeenCells(site_id, "intensity", session);
  ASSERT_TRUE(cells.ok()) << cells.message();
  ASSERT_EQ(cells->size(), 4u);
  EXPECT_EQ((*cells)[0].cell, 1);
  EXPECT_EQ((*cells)[0].least_level_db, 45.0);
  EXPECT_EQ((*cells)[1].least_level_db, 40.0);
  EXPECT_FALSE((*cells)[2].least_level_db.has_value());
  EXPECT_EQ((*cells)[3].cell, 9);
  EXPECT_FALSE((*cells)[3].least_level_db.has_value());
}

TEST_F(StorageTest, ASiteKeepsItsMap) {
  auto db = OpenOrDie();
  Repository repo(*db);
  const auto first = repo.FindOrCreateSite(Site("plant", "map A"), 1);
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(first->map_sha256, Sha256Hex("map A"));
  const auto again = repo.FindOrCreateSite(Site("plant", "map A"), 2);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->id, first->id);
  const auto other = repo.FindOrCreateSite(Site("plant", "map B"), 3);
  ASSERT_FALSE(other.ok());
  EXPECT_NE(other.message().find("site \"plant\": the prior map differs"), std::string::npos) << other.message();
  EXPECT_EQ(repo.ListSites()->size(), 1u);
}

TEST_F(StorageTest, OlderDatabasesAreUpgradedNewerOnesRefused) {
  const std::vector<Migration> v1 = {EmbeddedMigrations().front()};
  std::vector<Migration> v2 = v1;
  v2.push_back({2, "0002_test.sql", "CREATE TABLE extra (x INTEGER);"});
  EXPECT_EQ(OpenOrDie(v1)->schema_version(), 1);
  {
    auto db = OpenOrDie(v2);
    EXPECT_EQ(db->schema_version(), 2);
    EXPECT_TRUE(db->Exec("INSERT INTO extra VALUES (1)").ok());
  }
  const auto refused = Database::Open(Path(), {}, v1);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("schema version 2, newer than this server's 1"), std::string::npos)
      << refused.message();
}

TEST_F(StorageTest, AFailingMigrationIsRolledBackAndNamed) {
  std::vector<Migration> bad = {EmbeddedMigrations().front(), {2, "0002_broken.sql", "CREATE TABLE t (x); SELEC 1;"}};
  const auto db = Database::Open(Path(), {}, bad);
  ASSERT_FALSE(db.ok());
  EXPECT_NE(db.message().find("migration 0002_broken.sql failed"), std::string::npos) << db.message();
  auto reopened = OpenOrDie({EmbeddedMigrations().front()});
  EXPECT_EQ(reopened->schema_version(), 1);
  EXPECT_FALSE(reopened->Exec("SELECT * FROM t").ok());  // rolled back with the migration
}

TEST(Sha256Test, KnownVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(Sha256Hex(std::string(1000000, 'a')), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

}  // namespace
}  // namespace sonomap::storage
