// The REST API without a transport: a real SQLite file, targets in, status,
// type and JSON out.

#include "server/api/rest.h"

#include <gtest/gtest.h>

#include <boost/json.hpp>

#include "server/storage/repository.h"
#include "tests/test_dir.h"

namespace sonomap::api {
namespace {

namespace json = boost::json;

class RestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("rest");
    auto db = storage::Database::Open((dir_ / "db").string());
    ASSERT_TRUE(db.ok()) << db.message();
    storage::Repository repo(**db);
    const auto site = repo.FindOrCreateSite({"lab", "map", 0.05, -1, -2, 10, 20}, 1'700'000'000'000'000'000);
    const auto robot = repo.FindOrCreateRobot("r1", 1);
    const auto session = repo.CreateSession(site->id, *robot, -500'000'000, "hello");  // before 1970
    std::vector<storage::FrameRow> frames = {{*session, 1, 1, 1, "f"}, {*session, 2, 2, 2, "f"}};
    ASSERT_TRUE(repo.InsertFrames(frames).ok());
    ASSERT_TRUE(repo.CloseSession(*session, 1'700'000'000'123'456'789).ok());
    auto reader = storage::Database::Open((dir_ / "db").string());
    ASSERT_TRUE(reader.ok());
    rest_ = std::make_unique<RestApi>(std::move(reader).value(), metrics_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  json::value Get(const std::string& target, int status = 200) {
    const RestResponse r = rest_->Handle("GET", target);
    EXPECT_EQ(r.status, status) << target << ": " << r.body;
    EXPECT_EQ(r.content_type, "application/json");
    return json::parse(r.body);
  }
  std::filesystem::path dir_;
  Metrics metrics_;
  std::unique_ptr<RestApi> rest_;
};

TEST_F(RestTest, SitesSessionsAndHealth) {
  EXPECT_EQ(Get("/api/v1/health").at("status"), "ok");
  const auto sites = Get("/api/v1/sites");
  ASSERT_EQ(sites.as_array().size(), 1u);
  EXPECT_EQ(sites.at(0).at("name"), "lab");
  EXPECT_EQ(sites.at(0).at("created_at"), "2023-11-14T22:13:20.000Z");
  EXPECT_EQ(Get("/api/v1/sites/lab").at("width"), 10);
  const auto sessions = Get("/api/v1/sites/lab/sessions");
  ASSERT_EQ(sessions.as_array().size(), 1u);
  EXPECT_EQ(sessions.at(0).at("frame_count"), 2);
  EXPECT_EQ(sessions.at(0).at("status"), "closed");
  EXPECT_EQ(sessions.at(0).at("started_at"), "1969-12-31T23:59:59.500Z");  // valid RFC 3339 before 1970
  EXPECT_EQ(sessions.at(0).at("ended_at"), "2023-11-14T22:13:20.123Z");
  const auto one = Get("/api/v1/sessions/" + std::to_string(sessions.at(0).at("id").as_int64()));
  EXPECT_EQ(one.at("site"), "lab");
  EXPECT_EQ(one.at("last_seq"), 2);
}

TEST_F(RestTest, ErrorsAreJsonWithTheRightStatus) {
  EXPECT_EQ(Get("/api/v1/sites/nowhere", 404).at("error"), "no site \"nowhere\"");
  Get("/api/v1/sessions/x1", 400);
  Get("/api/v1/sessions/999", 404);
  Get("/api/v1/nothing", 404);
  Get("/api/v1/sites/../x", 400);
  EXPECT_EQ(Get("/api/v1/sites/.hidden", 400).at("error"),
            "site: expected 1-64 characters of [A-Za-z0-9._-], not starting with '.' and without \"..\", got \".hidden\"");
  EXPECT_EQ(rest_->Handle("POST", "/api/v1/sites").status, 405);
}

TEST_F(RestTest, MetricsInThePrometheusFormat) {
  ++metrics_.frames_stored;
  ++metrics_.sessions_refused[4];
  const RestResponse r = rest_->Handle("GET", "/metrics");
  EXPECT_EQ(r.status, 200);
  EXPECT_NE(r.body.find("sonomap_frames_stored_total 1\n"), std::string::npos);
  EXPECT_NE(r.body.find("sonomap_sessions_refused_total{reason=\"map_mismatch\"} 1\n"), std::string::npos);
  EXPECT_NE(r.body.find("# TYPE sonomap_ingest_latency_seconds histogram"), std::string::npos);
}

// Storage that fails: health says so with 503 (for orchestrators), and no
// response carries SQL text (the server's log has it).
TEST_F(RestTest, StorageFailuresAre503AndKeepTheirSqlToTheLog) {
  std::string writer_error;
  rest_->SetStorageCheck([&] { return writer_error; });
  EXPECT_EQ(Get("/api/v1/health").at("status"), "ok");
  writer_error = "disk I/O error";
  EXPECT_EQ(Get("/api/v1/health", 503).at("status"), "storage_failing");
  writer_error.clear();
  {
    auto side = storage::Database::Open((dir_ / "db").string());
    ASSERT_TRUE(side.ok());
    ASSERT_TRUE((*side)->Exec("PRAGMA foreign_keys = OFF; DROP TABLE sessions; DROP TABLE sites;").ok());
  }
  const auto health = Get("/api/v1/health", 503);
  EXPECT_EQ(health.at("status"), "storage_failing");
  const RestResponse sites = rest_->Handle("GET", "/api/v1/sites");
  EXPECT_EQ(sites.status, 500);
  EXPECT_EQ(sites.body.find("no such table"), std::string::npos) << sites.body;
  EXPECT_NE(sites.body.find("the server's log has the details"), std::string::npos) << sites.body;
}

}  // namespace
}  // namespace sonomap::api
