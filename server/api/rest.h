#pragma once
// The REST API (JSON) and /metrics, independent of the transport: a request
// target in, a status, content type and body out.
//
//   GET /api/v1/health                  200 ok, or 503 when storage fails
//   GET /api/v1/sites
//   GET /api/v1/sites/{site}
//   GET /api/v1/sites/{site}/sessions
//   GET /api/v1/sites/{site}/sources?method=intensity[&min_level_db=X][&bbox=x0,y0,x1,y1]
//   GET /api/v1/sessions/{id}
//   GET /metrics                         (Prometheus text format)
//
// Reads go through their own database connection (WAL: readers never block
// the writer), one request at a time.

#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>
#include <string>

#include "common/status.h"
#include "server/api/metrics.h"
#include "server/mapping/mapping_engine.h"
#include "server/storage/database.h"

namespace sonomap::api {

struct RestResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
};

class RestApi {
 public:
  RestApi(std::unique_ptr<storage::Database> reader, const Metrics& metrics);
  // `method` as sent ("GET"); `target` the request target (path and query).
  RestResponse Handle(const std::string& method, const std::string& target);
  // What health reports besides its own read: "" when the writer's storage
  // is fine, else its last error (for operators: health is 503 then).
  void SetStorageCheck(std::function<std::string()> check) { storage_check_ = std::move(check); }
  // The mapping engines' sources (the feed's published snapshot): nullopt
  // when the site has no map of that method yet.
  using SourcesProvider =
      std::function<std::optional<std::vector<mapping::MapSource>>(int64_t site_id, const std::string& method)>;
  void SetSourcesProvider(SourcesProvider provider) { sources_ = std::move(provider); }

 private:
  RestResponse StorageError(const std::string& what, const Status& status);
  std::function<std::string()> storage_check_;
  SourcesProvider sources_;
  std::mutex mutex_;
  std::unique_ptr<storage::Database> db_;
  const Metrics& metrics_;
};

}  // namespace sonomap::api
