#pragma once
// The REST API (JSON, PNG, protobuf, zip) and /metrics, independent of the
// transport: a request in, a status, content type and body out. The routes
// are Routes(); server/api/openapi.json documents each one (a test checks
// that the two agree) and is served at /api/v1/openapi.json.
//
// Reads go through their own database connection (WAL: readers never block
// the writer), one request at a time; map layers are read from the mapping
// feed's engines (MapBackend::query), never from the I/O thread's state.

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <boost/json.hpp>

#include "common/status.h"
#include "server/api/metrics.h"
#include "server/api/shards.h"
#include "mapping/mapping_engine.h"
#include "server/storage/database.h"
#include "server/storage/repository.h"

namespace sonomap::api {

struct RestRequest {
  std::string method = "GET";
  std::string target;   // path and query
  std::string body;
  std::string accept;   // the Accept header
  bool admin = false;   // the caller may change things (admin token, or no --auth)
};

struct RestResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::string content_disposition;  // for downloads; empty: none
};

// What REST needs of the maps; each function may be unset (no maps).
struct MapBackend {
  // The published sources of a site's engine (nullopt: no such map yet).
  std::function<std::optional<mapping::MapSnapshot>(int64_t site_id, const std::string& engine)> sources;
  // Runs fn on the feed's thread with the engine; false when it did not get to it in time.
  std::function<bool(int64_t site_id, const std::string& engine, std::function<void(const mapping::MappingEngine*)> fn)> query;
  // Starts a rebuild (parameters already validated).
  std::function<void(int64_t site_id, std::optional<std::string> parameters, std::function<void(double)> progress,
                     std::function<void(const Status&)> done)>
      rebuild;
};

struct Route {
  const char* method;
  const char* pattern;  // "/api/v1/sites/{site}/sources"
  bool admin_only = false;  // changes things: refused (403) without an admin token
};

class RestApi {
 public:
  RestApi(std::unique_ptr<storage::Database> reader, const Metrics& metrics);
  RestResponse Handle(const RestRequest& request);
  RestResponse Handle(const std::string& method, const std::string& target) {
    return Handle(RestRequest{method, target, "", "", true});
  }
  // What health reports besides its own read: "" when the writer's storage
  // is fine, else its last error (for operators: health is 503 then).
  void SetStorageCheck(std::function<std::string()> check) { storage_check_ = std::move(check); }
  // Where the sessions' archives are (the retention's --archive-dir): an
  // archived session's timeline is read from there.
  void SetArchiveDir(std::string dir) { archive_dir_ = std::move(dir); }
  void SetMapBackend(MapBackend backend) { maps_ = std::move(backend); }
  // This server as one of several shards: its name, and the others' sites
  // and health (GET /api/v1/sites gathers them, GET /api/v1/shards).
  void SetShards(Shards shards) { shards_ = std::move(shards); }
  // The most cells one layer answer holds (JSON or protobuf); a larger one
  // is refused (413) with the map's extent, to ask for a part with bbox=.
  static constexpr size_t kMaxLayerCells = 1 << 20;
  void SetMaxLayerCells(size_t cells) { max_layer_cells_ = cells; }

  static const std::vector<Route>& Routes();
  // The routes the HTTP session answers itself (they set cookies:
  // server/net/http_session.cpp), documented with the others.
  static const std::vector<Route>& TransportRoutes();
  static const char* OpenApiJson();

 private:
  struct Job {
    int64_t id = 0;
    std::string site;
    std::string state = "queued";  // queued | running | done | failed
    double progress = 0;
    std::string message;
  };
  struct Jobs {
    std::mutex mutex;
    int64_t next_id = 1;
    std::map<int64_t, Job> by_id;
  };
  using Captures = std::map<std::string, std::string>;
  using Query = std::map<std::string, std::string>;
  using Handler = RestResponse (RestApi::*)(const RestRequest&, const Captures&, const Query&);
  // The one route table: Routes() and Handle() both read it.
  struct Endpoint {
    Route route;
    Handler handler;
  };
  static const std::vector<Endpoint>& Endpoints();

  RestResponse StorageError(const std::string& what, const Status& status);
  RestResponse Health(const RestRequest&, const Captures&, const Query&);
  RestResponse OpenApi(const RestRequest&, const Captures&, const Query&);
  RestResponse ListSites(const RestRequest&, const Captures&, const Query&);
  RestResponse ListShards(const RestRequest&, const Captures&, const Query&);
  RestResponse GetSite(const RestRequest&, const Captures&, const Query&);
  RestResponse ListSessions(const RestRequest&, const Captures&, const Query&);
  RestResponse Sources(const RestRequest&, const Captures&, const Query&);
  RestResponse SourcesGeoJson(const RestRequest&, const Captures&, const Query&);
  RestResponse Rays(const RestRequest&, const Captures&, const Query&);
  RestResponse Changes(const RestRequest&, const Captures&, const Query&);
  RestResponse LayerRaw(const RestRequest&, const Captures&, const Query&);
  RestResponse LayerPng(const RestRequest&, const Captures&, const Query&);
  RestResponse ExportRos(const RestRequest&, const Captures&, const Query&);
  RestResponse Rebuild(const RestRequest&, const Captures&, const Query&);
  RestResponse GetJob(const RestRequest&, const Captures&, const Query&);
  RestResponse GetSession(const RestRequest&, const Captures&, const Query&);
  RestResponse Timeline(const RestRequest&, const Captures&, const Query&);
  RestResponse SessionFrames(const RestRequest&, const Captures&, const Query&);
  RestResponse Prometheus(const RestRequest&, const Captures&, const Query&);

  // The site named in the path, or the response to give instead.
  struct SiteOrError {
    std::optional<storage::SiteRecord> site;
    RestResponse error;
  };
  SiteOrError FindSite(const std::string& name);
  // The session of a path's {id}; with ?site= in the query it must be that
  // site's (404 otherwise).
  struct SessionOrError {
    std::optional<storage::SessionRecord> record;
    RestResponse error;
  };
  SessionOrError FindSession(const std::string& id_text, const Query& query);
  // Nothing when session `id` is one of the site's and has ended; else the
  // response to give, naming the query's `field` (404: not the site's; 409:
  // still open, and a session's sources are taken at its end).
  std::optional<RestResponse> CheckEndedSession(storage::Repository& repo, const storage::SiteRecord& site,
                                                const std::string& field, int64_t id);
  // The sources a query asks for (live, or at a session's end), filtered;
  // `sessions` gets each one's (first, last) session (0: none). Nothing, or
  // the response to give instead.
  std::optional<RestResponse> CollectSources(const storage::SiteRecord& site, const Query& query, std::string& method,
                                             std::vector<mapping::MapSource>& out,
                                             std::vector<std::pair<int64_t, int64_t>>& sessions);
  // The sources of a sources or sources.geojson request as REST's JSON
  // objects in `out`; nothing, or the response to give instead.
  std::optional<RestResponse> SourceObjects(const Captures& captures, const Query& query, std::string& site_name,
                                            std::vector<boost::json::object>& out);
  // The engine's layer in `out`; nothing, or the response to give instead.
  std::optional<RestResponse> ReadLayer(const storage::SiteRecord& site, const std::string& engine, const std::string& sector,
                                        mapping::LayerGrid& out, std::string& resolved);

  std::function<std::string()> storage_check_;
  std::string archive_dir_;
  Shards shards_;
  size_t max_layer_cells_ = kMaxLayerCells;
  MapBackend maps_;
  std::shared_ptr<Jobs> jobs_ = std::make_shared<Jobs>();
  std::mutex mutex_;  // db_
  std::unique_ptr<storage::Database> db_;
  const api::Metrics& metrics_;
};

}  // namespace sonomap::api
