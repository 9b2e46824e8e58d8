// The agent's spool: frames in, acknowledged frames out, the session state
// kept, and a corrupt or foreign spool refused with a line naming the file.

#include "robot_agent/uplink/spool.h"
#include "robot_agent/uplink/uplink.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include "tests/test_dir.h"

#include <fstream>

namespace sonomap::uplink {
namespace {

class SpoolTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = ::sonomap::testing::FreshTestDir("spool"); }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Path() const { return (dir_ / "spool.db").string(); }
  std::filesystem::path dir_;
};

TEST_F(SpoolTest, KeepsFramesUntilAcknowledgedAndSurvivesReopening) {
  {
    auto spool = Spool::Open(Path());
    ASSERT_TRUE(spool.ok()) << spool.message();
    for (uint64_t seq = 1; seq <= 10; ++seq) ASSERT_TRUE((*spool)->Append(seq, "frame" + std::to_string(seq)).ok());
    ASSERT_TRUE((*spool)->Append(3, "again").ok());  // idempotent per seq
    ASSERT_TRUE((*spool)->AckUpTo(4).ok());
    ASSERT_TRUE((*spool)->Set("session_id", "42").ok());
  }
  auto spool = Spool::Open(Path());
  ASSERT_TRUE(spool.ok());
  const auto rest = (*spool)->After(0, 100);
  ASSERT_TRUE(rest.ok());
  ASSERT_EQ(rest->size(), 6u);
  EXPECT_EQ(rest->front().first, 5u);
  EXPECT_EQ(rest->front().second, "frame5");
  EXPECT_EQ((*spool)->After(7, 2)->size(), 2u);
  EXPECT_EQ(*(*spool)->LastSeq(), 10u);  // kept although 1-4 are gone
  EXPECT_EQ(*(*spool)->GetNumber("session_id"), 42u);
  EXPECT_FALSE((*(*spool)->Get("hello")).has_value());
  ASSERT_TRUE((*spool)->Clear().ok());
  EXPECT_EQ(*(*spool)->LastSeq(), 0u);
  EXPECT_TRUE((*spool)->After(0, 100)->empty());
}

TEST_F(SpoolTest, ACorruptValueIsAnErrorNotACrash) {
  auto spool = Spool::Open(Path());
  ASSERT_TRUE(spool.ok());
  ASSERT_TRUE((*spool)->Set("session_id", "12abc").ok());
  ASSERT_TRUE((*spool)->Set("last_seq", "").ok());
  EXPECT_EQ((*spool)->GetNumber("session_id").message(), Path() + ": corrupt spool: session_id is \"12abc\", not a number");
  EXPECT_FALSE((*spool)->LastSeq().ok());
}

TEST_F(SpoolTest, AnotherApplicationsDatabaseIsRefusedByName) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(Path().c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE frames (x TEXT); CREATE TABLE state (a, b, c);", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  auto spool = Spool::Open(Path());
  ASSERT_TRUE(spool.ok());  // the tables exist under the same names...
  const Status s = (*spool)->Append(1, "frame");  // ...but not with Sonomap's columns
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind(Path() + ": not a usable spool: ", 0), 0u) << s.message();
}

TEST_F(SpoolTest, NotADatabaseIsRefusedByName) {
  std::ofstream(Path()) << "this is not an SQLite file, but it is long enough to have a header page of its own......";
  auto spool = Spool::Open(Path());
  ASSERT_FALSE(spool.ok());
  EXPECT_NE(spool.message().find(Path()), std::string::npos) << spool.message();
}

// An IPv6 server is written in brackets and resolved without them.
TEST(ServerUrlTest, HostsPortsAndIpv6) {
  auto o = ParseServerUrl("ws://[::1]:8080");
  ASSERT_TRUE(o.ok()) << o.message();
  EXPECT_EQ(o->host, "::1");
  EXPECT_EQ(o->port, 8080);
  o = ParseServerUrl("wss://robots.example:443/ws/agent");
  ASSERT_TRUE(o.ok()) << o.message();
  EXPECT_EQ(o->host, "robots.example");
  EXPECT_TRUE(o->tls);
  EXPECT_FALSE(ParseServerUrl("ws://[::1:8080").ok());
  EXPECT_FALSE(ParseServerUrl("ws://:8080").ok());
}

}  // namespace
}  // namespace sonomap::uplink
