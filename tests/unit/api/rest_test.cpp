// The REST API without a transport: a real SQLite file, targets in, status,
// type and JSON out.

#include "server/api/rest.h"

#include <gtest/gtest.h>

#include <boost/json.hpp>

#include <set>

#include "wire/map_conversions.h"
#include "proto/sonomap/v1/map.pb.h"
#include "server/api/zip.h"
#include "mapping/intensity_engine.h"
#include "mapping/raytrace_engine.h"
#include "mapping/map_source_json.h"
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

// One of several shards: the peers' sites as they last answered, each with
// its shard, a silent peer's marked; ?site= holds a session to its site.
TEST_F(RestTest, ShardsGatherTheirSitesAndSessionsHoldToTheirSite) {
  EXPECT_EQ(Get("/api/v1/shards", 404).at("error"), "this server is not one of several shards (--shard-name and --shard-peers)");
  rest_->SetShards({"a", [] {
                      return std::vector<ShardState>{{"b", "http://h:1", true, "", 1, 1, R"([{"name":"hall"}])"},
                                                     {"c", "http://h:2", false, "Connection refused", 2, 1, R"([{"name":"yard"}])"},
                                                     {"d", "http://h:3", false, "not asked yet", 0, 0, ""}};
                    }});
  const auto sites = Get("/api/v1/sites").as_array();
  ASSERT_EQ(sites.size(), 3u);
  EXPECT_EQ(sites[0].at("name"), "lab");
  EXPECT_EQ(sites[0].at("shard"), "a");
  EXPECT_EQ(sites[1].at("name"), "hall");
  EXPECT_EQ(sites[1].at("shard"), "b");
  EXPECT_FALSE(sites[1].as_object().contains("shard_unreachable"));
  EXPECT_EQ(sites[2].at("shard_unreachable"), "Connection refused");
  EXPECT_EQ(Get("/api/v1/sites?scope=local").as_array().size(), 1u);
  const auto shards = Get("/api/v1/shards").as_array();
  ASSERT_EQ(shards.size(), 4u);
  EXPECT_EQ(shards[0].at("sites"), 1);
  EXPECT_EQ(shards[2].at("error"), "Connection refused");
  EXPECT_EQ(shards[3].at("sites"), 0);
  const auto id = std::to_string(Get("/api/v1/sites/lab/sessions").at(0).at("id").as_int64());
  EXPECT_EQ(Get("/api/v1/sessions/" + id + "?site=lab").at("site"), "lab");
  EXPECT_EQ(Get("/api/v1/sessions/" + id + "?site=hall", 404).at("error").as_string(), "no session " + id + " on site \"hall\"");
  EXPECT_EQ(Get("/api/v1/sessions/" + id + "?sight=lab", 400).at("error"), "unknown parameter \"sight\" (site)");
  EXPECT_EQ(Get("/api/v1/jobs/1?site=lab", 404).at("error"), "no job 1 on site \"lab\" (jobs are kept until the server restarts)");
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

// Targets as clients write them: URLSearchParams encodes bbox's commas as
// %2C and a space as '+'; an escaped name reads as the name. A malformed
// escape, or one that spells "..", is refused with the reason.
TEST_F(RestTest, PercentEscapedTargetsReadAsTheirCharacters) {
  EXPECT_EQ(Get("/api/v1/sites/%6Cab").at("name"), "lab");
  const RestResponse plain = rest_->Handle("GET", "/api/v1/sites/lab/sources?method=intensity&bbox=0,0,1,1");
  const RestResponse escaped = rest_->Handle("GET", "/api/v1/sites/lab/sources?method=%69ntensity&bbox=0%2C0%2C1%2C1");
  EXPECT_EQ(escaped.status, plain.status);
  EXPECT_EQ(escaped.body, plain.body);
  EXPECT_EQ(Get("/api/v1/sites/lab/sources?bbox=0%2C0", 400).at("error"), Get("/api/v1/sites/lab/sources?bbox=0,0", 400).at("error"));
  EXPECT_NE(Get("/api/v1/sites/lab/sources?method=in+tensity", 400).at("error").as_string().find("got \"in tensity\""),
            std::string::npos);
  for (const char* bad : {"/api/v1/sites/%", "/api/v1/sites/la%4", "/api/v1/sites/la%G1", "/api/v1/sites/lab%00"})
    EXPECT_EQ(Get(bad, 400).at("error"),
              "bad request target: a malformed percent-escape, or one of a control character, in the path")
        << bad;
  EXPECT_EQ(Get("/api/v1/sites/lab/sources?bbox=%ZZ", 400).at("error"),
            "query: \"bbox=%ZZ\": a malformed percent-escape, or one of a control character");
  EXPECT_EQ(Get("/api/v1/sites/%2E%2E/x", 400).at("error"), "bad request target");
  EXPECT_EQ(Get("/api/v1/sites/lab%2Fsessions", 400).at("error").as_string().find("site: expected"), 0u);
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

namespace sonomap::api {
namespace {

// Every route is in the OpenAPI document with its method, and the document
// has nothing that is not a route.
TEST(OpenApiTest, DocumentsExactlyTheRoutes) {
  const json::value doc = json::parse(RestApi::OpenApiJson());
  EXPECT_EQ(std::string(doc.at("openapi").as_string().c_str()).substr(0, 2), "3.");
  std::set<std::pair<std::string, std::string>> documented, routed;
  for (const auto& [path, item] : doc.at("paths").as_object())
    for (const auto& [verb, op] : item.as_object()) {
      std::string upper(verb);
      for (auto& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
      documented.insert({std::string(path), upper});
      EXPECT_TRUE(op.as_object().contains("responses")) << path;
    }
  for (const Route& r : RestApi::Routes()) routed.insert({r.pattern, r.method});
  for (const Route& r : RestApi::TransportRoutes()) routed.insert({r.pattern, r.method});
  EXPECT_EQ(documented, routed);
  // A route only an admin may call says so with its 403.
  for (const Route& r : RestApi::Routes()) {
    std::string verb(r.method);
    for (auto& c : verb) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    const auto& responses = doc.at("paths").at(r.pattern).at(verb).at("responses").as_object();
    EXPECT_EQ(responses.contains("403"), r.admin_only) << r.method << " " << r.pattern;
  }
}

TEST(ZipTest, StoredFilesWithTheirCrc) {
  EXPECT_EQ(Crc32("123456789"), 0xCBF43926u);  // the CRC-32 check value
  const std::string zip = StoredZip({{"a.txt", "hello"}, {"b.pgm", std::string(1000, '\xfe')}});
  EXPECT_EQ(zip.substr(0, 4), std::string("PK\x03\x04", 4));
  EXPECT_NE(zip.find("a.txt"), std::string::npos);
  EXPECT_NE(zip.find("hello"), std::string::npos);
  EXPECT_EQ(zip.substr(zip.size() - 22, 4), std::string("PK\x05\x06", 4));  // end of central directory, no comment
}

// A real site with a real map and a real intensity engine behind the REST
// API (its feed is stood in for by a direct call: MapFeed::Query is tested
// in map_feed_test).
class RestMapsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("rest-maps");
    auto db = storage::Database::Open((dir_ / "db").string());
    ASSERT_TRUE(db.ok()) << db.message();
    storage::Repository repo(**db);
    OccupancyGrid grid(40, 30, 0.1, {-1.0, -1.0}, Cell::kFree);
    for (int y = 0; y < 30; ++y) grid.set({30, y}, Cell::kOccupied);
    const std::string map = ToProto(grid).SerializeAsString();
    auto site = repo.FindOrCreateSite({"lab", map, 0.1, -1, -1, 40, 30}, 1);
    ASSERT_TRUE(site.ok()) << site.message();
    site_id_ = site->id;
    const auto robot = repo.FindOrCreateRobot("r1", 1);
    for (int k = 0; k < 2; ++k) {
      sessions_[k] = *repo.CreateSession(site_id_, *robot, 1, "hello");
      ASSERT_TRUE(repo.CloseSession(sessions_[k], 2).ok());
    }
    // Session 1 heard a source at (2, 0) and one at (2, 1); session 2 saw
    // both places and heard only the first, 2 dB louder.
    mapping::MapSource a, b;
    a.x = 2.0, a.y = 0.0, a.level_db = 50;
    b.x = 2.0, b.y = 1.0, b.level_db = 45;
    mapping::MapSource a2 = a;
    a2.level_db = 52;
    ASSERT_TRUE(repo.SaveSessionSources(site_id_, "intensity", sessions_[0], 10, mapping::SourcesToJson({a, b})).ok());
    ASSERT_TRUE(repo.SaveSessionSources(site_id_, "intensity", sessions_[1], 20, mapping::SourcesToJson({a2})).ok());
    std::vector<storage::Repository::SeenCell> seen;  // blocks of 0.25 m: at 0.1 m cells, 3 cells (0.3 m)
    for (int x = 8; x <= 11; ++x)
      for (int y = 0; y < 10; ++y) seen.push_back({mapping::CellKey{x, y}.Pack(), std::nullopt});  // any level heard
    ASSERT_TRUE(repo.AddSeenCells(site_id_, "intensity", sessions_[1], seen).ok());
    auto reader = storage::Database::Open((dir_ / "db").string());
    ASSERT_TRUE(reader.ok());
    rest_ = std::make_unique<RestApi>(std::move(reader).value(), metrics_);
    mapping::SiteContext context{site_id_, "lab", grid, "{}"};
    engine_ = std::move(mapping::IntensityEngine::Create(context)).value();
    // The ray engine, fed a robot at x = 0.5 that hears a source on the
    // wall at (2, 0) in MUSIC scans.
    raytrace_ = std::move(mapping::RaytraceEngine::Create(context, mapping::RaytraceEngine::Kind::kThreeLayer)).value();
    mapping::ChangeSet changed;
    for (int i = 0; i < 30; ++i) {
      sensor::Frame f;
      f.seq = static_cast<uint64_t>(i + 1);
      f.pose = {0.5, -0.6 + 0.04 * i, 0.0};
      sensor::AudioScan scan;
      scan.method = sensor::DoaMethod::kMusic;
      const double bearing = std::atan2(0.0 - f.pose.y, 2.0 - f.pose.x);
      for (int k = 0; k < 72; ++k) {
        const double d = WrapAngle(kTwoPi * k / 72 - bearing) / DegToRad(8);
        scan.powers.push_back(static_cast<float>(1 + 20 * std::exp(-0.5 * d * d)));
      }
      f.audio_scans.push_back(scan);
      ASSERT_TRUE(raytrace_->AddFrame({sessions_[1], "r1", nullptr}, f, changed).ok());
    }
    MapBackend backend;
    backend.sources = [this](int64_t, const std::string& engine) {
      mapping::MapSource ray;
      ray.x = 2.0, ray.probability = 0.97, ray.cluster_size = 12, ray.on_wall = true, ray.confidence = 0.97;
      if (engine == "fused") {  // one source it is sure of, one it doubts
        mapping::MapSource sure = live_, doubtful = live_;
        sure.confidence = 0.9;
        doubtful.x = 3.0, doubtful.confidence = 0.2;
        return std::optional<mapping::MapSnapshot>(mapping::MapSnapshot{{sure, doubtful}, ""});
      }
      return std::optional<mapping::MapSnapshot>(mapping::MapSnapshot{{engine == "raytrace" ? ray : live_}, ""});
    };
    backend.query = [this](int64_t, const std::string& engine, std::function<void(const mapping::MappingEngine*)> fn) {
      fn(engine == "intensity" ? static_cast<const mapping::MappingEngine*>(engine_.get())
                               : engine == "raytrace" ? raytrace_.get() : nullptr);
      return true;
    };
    backend.rebuild = [this](int64_t, std::optional<std::string> parameters, std::function<void(double)> progress,
                             std::function<void(const Status&)> done) {
      rebuilt_with_ = parameters.value_or("(none)");
      progress(0.5);
      done(OkStatus());
    };
    rest_->SetMapBackend(backend);
    live_.x = 2.0, live_.y = 0.05, live_.level_db = 51;
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  RestResponse Do(const std::string& method, const std::string& target, const std::string& body = "", bool admin = true,
                  const std::string& accept = "") {
    return rest_->Handle(RestRequest{method, target, body, accept, admin});
  }
  std::filesystem::path dir_;
  Metrics metrics_;
  std::unique_ptr<RestApi> rest_;
  std::unique_ptr<mapping::IntensityEngine> engine_;
  std::unique_ptr<mapping::RaytraceEngine> raytrace_;
  int64_t site_id_ = 0, sessions_[2] = {0, 0};
  mapping::MapSource live_;
  std::string rebuilt_with_;
};

TEST_F(RestMapsTest, SourcesLiveAndPerSessionWithTheSessionsThatHeardThem) {
  const auto live = json::parse(Do("GET", "/api/v1/sites/lab/sources?method=intensity").body).as_array();
  ASSERT_EQ(live.size(), 1u);
  EXPECT_EQ(live[0].at("id"), "intensity-1");
  // Without a method: the fused answer (what the feed published for it),
  // the sources more likely right than not; with min_confidence=0 the
  // doubtful too; an engine's list is not cut by its own confidence.
  const auto fused = json::parse(Do("GET", "/api/v1/sites/lab/sources").body).as_array();
  ASSERT_EQ(fused.size(), 1u);
  EXPECT_EQ(fused.at(0).at("id"), "fused-1");
  EXPECT_EQ(fused.at(0).at("confidence").to_number<double>(), 0.9);
  const auto candidates = json::parse(Do("GET", "/api/v1/sites/lab/sources?min_confidence=0").body).as_array();
  ASSERT_EQ(candidates.size(), 2u);
  EXPECT_EQ(candidates.at(1).at("confidence").to_number<double>(), 0.2);
  EXPECT_EQ(json::parse(Do("GET", "/api/v1/sites/lab/sources?min_confidence=0.1&method=raytrace").body).as_array().size(), 1u);
  EXPECT_EQ(json::parse(Do("GET", "/api/v1/sites/lab/sources.geojson?min_confidence=0").body).at("features").as_array().size(), 2u);
  const RestResponse bad = Do("GET", "/api/v1/sites/lab/sources?min_confidence=2");
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(json::parse(bad.body).at("error"), "min_confidence: expected a number in [0, 1], got \"2\"");
  EXPECT_EQ(live[0].at("first_session"), sessions_[0]);
  EXPECT_EQ(live[0].at("last_session"), sessions_[1]);
  const auto first =
      json::parse(Do("GET", "/api/v1/sites/lab/sources?method=intensity&session=" + std::to_string(sessions_[0])).body).as_array();
  ASSERT_EQ(first.size(), 2u);
  EXPECT_EQ(first[1].at("last_session"), sessions_[0]);  // (2, 1) was not heard again
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/sources?session=999").status, 404);
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/sources?session=abc").status, 400);
  const RestResponse geo = Do("GET", "/api/v1/sites/lab/sources.geojson?method=intensity");
  EXPECT_EQ(geo.content_type, "application/geo+json");
  const auto collection = json::parse(geo.body);
  EXPECT_EQ(collection.at("type"), "FeatureCollection");
  EXPECT_EQ(collection.at("features").at(0).at("geometry").at("coordinates").at(1).to_number<double>(), 0.05);
  EXPECT_FALSE(collection.at("features").at(0).at("properties").as_object().contains("x"));
}

TEST_F(RestMapsTest, ChangesBetweenTwoSessions) {
  const std::string a = std::to_string(sessions_[0]), b = std::to_string(sessions_[1]);
  const auto changes = json::parse(Do("GET", "/api/v1/sites/lab/changes?method=intensity&from_session=" + a + "&to_session=" + b).body);
  const auto& list = changes.at("changes").as_array();
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0].at("kind"), "unchanged");  // +2 dB is under the 3 dB default
  EXPECT_EQ(list[1].at("kind"), "disappeared");
  EXPECT_EQ(list[1].at("from").at("y").to_number<double>(), 1.0);
  const auto strict =
      json::parse(Do("GET", "/api/v1/sites/lab/changes?method=intensity&from_session=" + a + "&to_session=" + b + "&level_db=1").body);
  EXPECT_EQ(strict.at("changes").at(0).at("kind"), "level_changed");
  // Backwards, B's world is A's: what A did not hear again appeared... and nothing A saw is missing.
  const auto back = json::parse(Do("GET", "/api/v1/sites/lab/changes?method=intensity&from_session=" + b + "&to_session=" + a).body);
  EXPECT_EQ(back.at("changes").at(1).at("kind"), "appeared");
  EXPECT_EQ(json::parse(Do("GET", "/api/v1/sites/lab/changes?from_session=" + a).body).at("error"),
            "to_session: required (a session id of site lab)");
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/changes?from_session=" + a + "&to_session=77").status, 404);
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/changes?from_session=" + a + "&to_session=" + b + "&level_db=-1").status, 400);
  // B's seen cells were stored without levels (as before migration 0005):
  // any source would have been heard there, and no place level is claimed.
  EXPECT_EQ(changes.at("thresholds").at("place_db").to_number<double>(), 1.0);
  EXPECT_TRUE(list[1].at("other_place_level_db").is_null());
  EXPECT_EQ(json::parse(Do("GET", "/api/v1/sites/lab/changes?from_session=" + a + "&to_session=" + b + "&place_db=x").body)
                .at("error"),
            "place_db: expected a number >= 0, got \"x\"");
}

TEST_F(RestMapsTest, LayersAsJsonProtobufAndPng) {
  const auto grid = json::parse(Do("GET", "/api/v1/sites/lab/layers/intensity").body);
  EXPECT_EQ(grid.at("width"), 40);
  EXPECT_EQ(grid.at("values").as_array().size(), 40u * 30u);
  EXPECT_TRUE(grid.at("values").at(0).is_null());  // nothing heard yet
  const RestResponse proto = Do("GET", "/api/v1/sites/lab/layers/intensity?sector=2", "", true, "application/x-protobuf");
  EXPECT_EQ(proto.content_type, "application/x-protobuf");
  v1::MapLayer layer;
  ASSERT_TRUE(layer.ParseFromString(proto.body));
  EXPECT_EQ(layer.values_size(), 40 * 30);
  EXPECT_EQ(layer.layer(), "2");
  const RestResponse png = Do("GET", "/api/v1/sites/lab/layers/intensity.png");
  EXPECT_EQ(png.status, 200) << png.body;
  EXPECT_EQ(png.content_type, "image/png");
  EXPECT_EQ(png.body.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_EQ(json::parse(Do("GET", "/api/v1/sites/lab/layers/intensity?sector=0").body).at("error"),
            "sector: expected max or 1..6, got \"0\"");
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/layers/triangulation").status, 404);  // this backend has none
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/layers/music").status, 404);
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/layers/intensity?format=xml").status, 400);
}

// The map is 40 x 30 cells of 0.1 m from (-1, -1): a bbox answers the cells
// whose centres lie in it, with the part's origin; an answer over the cap is
// refused with the map's extent.
TEST_F(RestMapsTest, LayersByBboxAndTheirSizeCap) {
  const auto part = json::parse(Do("GET", "/api/v1/sites/lab/layers/intensity?bbox=0,0,0.5,0.2").body);
  EXPECT_EQ(part.at("width"), 5);   // centres -0.95 + 0.1 k: 0.05 .. 0.45
  EXPECT_EQ(part.at("height"), 2);  // 0.05, 0.15
  EXPECT_EQ(part.at("values").as_array().size(), 10u);
  EXPECT_NEAR(part.at("origin").at(0).to_number<double>(), 0.0, 1e-9);
  EXPECT_NEAR(part.at("origin").at(1).to_number<double>(), 0.0, 1e-9);
  EXPECT_EQ(part.at("offset_cells"), (json::array{10, 10}));
  // A box past the map's edges is cut to it; one outside it holds nothing.
  const auto all = json::parse(Do("GET", "/api/v1/sites/lab/layers/intensity?bbox=-100,-100,100,100").body);
  EXPECT_EQ(all.at("width"), 40);
  EXPECT_EQ(all.at("height"), 30);
  EXPECT_EQ(json::parse(Do("GET", "/api/v1/sites/lab/layers/intensity?bbox=50,50,60,60").body).at("error"),
            "bbox: holds no cell of the map (the map spans x -1.000..3.000, y -1.000..2.000 m)");
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/layers/intensity?bbox=1,1,0,0").status, 400);
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/layers/intensity?bbox=nan,0,1,1").status, 400);
  v1::MapLayer layer;
  ASSERT_TRUE(layer.ParseFromString(Do("GET", "/api/v1/sites/lab/layers/intensity?bbox=0,0,0.5,0.2&format=protobuf").body));
  EXPECT_EQ(layer.width(), 5u);
  EXPECT_EQ(layer.values_size(), 10);
  rest_->SetMaxLayerCells(100);
  const RestResponse big = Do("GET", "/api/v1/sites/lab/layers/intensity");
  EXPECT_EQ(big.status, 413);
  EXPECT_EQ(json::parse(big.body).at("error"),
            "the answer would hold 1200 cells (at most 100): ask for a part with bbox=x0,y0,x1,y1 "
            "(the map spans x -1.000..3.000, y -1.000..2.000 m)");
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/layers/intensity?bbox=0,0,0.5,0.2").status, 200);
}

TEST_F(RestMapsTest, RayEnginesSourcesLayersAndRays) {
  const auto sources = json::parse(Do("GET", "/api/v1/sites/lab/sources?method=raytrace").body).as_array();
  ASSERT_EQ(sources.size(), 1u);
  EXPECT_EQ(sources[0].at("id"), "raytrace-1");
  EXPECT_EQ(sources[0].at("probability").to_number<double>(), 0.97);
  EXPECT_EQ(sources[0].at("cluster_size"), 12);
  EXPECT_EQ(sources[0].at("on_wall"), true);
  EXPECT_TRUE(sources[0].at("level_db").is_null());
  EXPECT_EQ(json::parse(Do("GET", "/api/v1/sites/lab/sources?method=music").body).at("error"),
            "method: expected one of fused, intensity, raytrace, raytrace_plain, triangulation, got \"music\"");
  // The probability layer, its first without a name.
  const auto layer = json::parse(Do("GET", "/api/v1/sites/lab/layers/raytrace").body);
  EXPECT_EQ(layer.at("layer"), "probability");
  EXPECT_EQ(layer.at("unit"), "probability");
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/layers/raytrace?sector=max").status, 400);
  // The rays, each with its reason, for the site or one session.
  const auto rays = json::parse(Do("GET", "/api/v1/sites/lab/rays").body);
  EXPECT_EQ(rays.at("method"), "raytrace");
  ASSERT_EQ(rays.at("rays").as_array().size(), 30u);
  const auto& first = rays.at("rays").at(0);
  EXPECT_EQ(first.at("seq"), 1);
  EXPECT_EQ(first.at("session"), sessions_[1]);
  EXPECT_NEAR(first.at("x").to_number<double>(), 0.5, 1e-6);
  uint64_t counted = 0;
  for (const auto& [reason, n] : rays.at("counts").as_object()) counted += n.as_int64();
  EXPECT_EQ(counted, 30u);
  EXPECT_EQ(json::parse(Do("GET", "/api/v1/sites/lab/rays?session=" + std::to_string(sessions_[0])).body).at("rays").as_array().size(), 0u);
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/rays?session=abc").status, 400);
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/rays?method=intensity").status, 400);
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/rays?method=triangulation").status, 404);
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/rays?colour=red").status, 400);
  // A session that is not the site's is not found, as on /sources.
  const RestResponse none = Do("GET", "/api/v1/sites/lab/rays?session=999");
  EXPECT_EQ(none.status, 404) << none.body;
  EXPECT_EQ(json::parse(none.body).at("error"), "session: no session 999 on site \"lab\"");
  // A parameter given twice is refused: which one counted would be a guess.
  const RestResponse twice = Do("GET", "/api/v1/sites/lab/sources?method=raytrace&method=intensity");
  EXPECT_EQ(twice.status, 400);
  EXPECT_EQ(json::parse(twice.body).at("error"), "query: \"method\" given twice; give it once");
  // The render with its rays; a bad choice names the values.
  const RestResponse png = Do("GET", "/api/v1/sites/lab/layers/raytrace.png?rays=all");
  EXPECT_EQ(png.status, 200) << png.body;
  EXPECT_EQ(png.body.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_EQ(json::parse(Do("GET", "/api/v1/sites/lab/layers/raytrace.png?rays=some").body).at("error"),
            "rays: expected none, accepted, rejected or all, got \"some\"");
}

TEST_F(RestMapsTest, RosExportRebuildAndJobs) {
  const RestResponse zip = Do("GET", "/api/v1/sites/lab/export/ros");
  EXPECT_EQ(zip.content_type, "application/zip");
  EXPECT_NE(zip.body.find("lab.yaml"), std::string::npos);
  EXPECT_NE(zip.body.find("P5\n40 30\n255\n"), std::string::npos);
  EXPECT_NE(zip.content_disposition.find("lab-map.zip"), std::string::npos);
  const RestResponse refused = Do("POST", "/api/v1/sites/lab/rebuild", "", false);
  EXPECT_EQ(refused.status, 403);
  EXPECT_EQ(json::parse(refused.body).at("error"), "POST /api/v1/sites/{site}/rebuild needs an admin token");
  EXPECT_EQ(json::parse(Do("POST", "/api/v1/sites/lab/rebuild", R"({"parameters": {"intensity": {"sectors": 0}}})").body).at("error"),
            "intensity.sectors: expected an integer in [1, 72], got 0");
  EXPECT_EQ(Do("POST", "/api/v1/sites/lab/rebuild", R"({"parameters": {"music": {}}})").status, 400);
  EXPECT_EQ(Do("POST", "/api/v1/sites/lab/rebuild", R"({"colour": 1})").status, 400);
  const RestResponse started = Do("POST", "/api/v1/sites/lab/rebuild", R"({"parameters": {"intensity": {"sectors": 8}}})");
  ASSERT_EQ(started.status, 202) << started.body;
  EXPECT_EQ(rebuilt_with_, R"({"intensity":{"sectors":8}})");
  const std::string url = json::parse(started.body).at("status_url").as_string().c_str();
  const auto job = json::parse(Do("GET", url).body);
  EXPECT_EQ(job.at("state"), "done");
  EXPECT_EQ(job.at("progress").to_number<double>(), 1.0);
  EXPECT_EQ(Do("GET", "/api/v1/jobs/99").status, 404);
  EXPECT_EQ(Do("GET", "/api/v1/sites/lab/rebuild").status, 405);
}

}  // namespace
}  // namespace sonomap::api
