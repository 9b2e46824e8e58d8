// Fuzz target: the REST request path (routing, path captures, query
// parsing, each handler's parameter checks) on a real SQLite file with one
// site. The input is "METHOD TARGET\nBODY". Every request must get a
// response with a status, none may crash.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <unistd.h>

#include "wire/map_conversions.h"
#include "server/api/rest.h"
#include "server/storage/repository.h"

namespace {

sonomap::api::RestApi& Api() {
  static sonomap::api::Metrics metrics;
  static std::unique_ptr<sonomap::api::RestApi> api = [] {
    const std::string path = "/tmp/sonomap-fuzz-rest-" + std::to_string(getpid()) + ".db";
    std::filesystem::remove(path);
    auto db = sonomap::storage::Database::Open(path);
    if (!db.ok()) __builtin_trap();
    {
      auto writer = sonomap::storage::Database::Open(path);
      sonomap::storage::Repository repo(**writer);
      const sonomap::OccupancyGrid grid(20, 20, 0.1, Eigen::Vector2d(0, 0));
      const auto site = repo.FindOrCreateSite({"lab", sonomap::ToProto(grid).SerializeAsString(), 0.1, 0, 0, 20, 20}, 1);
      (void)repo.CreateSession(site->id, *repo.FindOrCreateRobot("r1", 1), 1, "hello");
    }
    return std::make_unique<sonomap::api::RestApi>(std::move(db).value(), metrics);
  }();
  return *api;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  const size_t space = input.find(' '), newline = input.find('\n');
  if (space == std::string::npos) return 0;
  sonomap::api::RestRequest request;
  request.method = input.substr(0, space);
  request.target = input.substr(space + 1, newline == std::string::npos ? std::string::npos : newline - space - 1);
  if (newline != std::string::npos) request.body = input.substr(newline + 1);
  request.admin = true;
  const auto response = Api().Handle(request);
  if (response.status < 100 || response.status > 599) __builtin_trap();
  return 0;
}
