#pragma once
// The server's records over a Database: sites (a named prior map), robots,
// sessions, and frames stored once per (session, seq).

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"
#include "server/storage/database.h"

namespace sonomap::storage {

struct SiteRecord {
  int64_t id = 0;
  std::string name;
  std::string map_sha256;
  double resolution = 0, origin_x = 0, origin_y = 0;
  int64_t width = 0, height = 0;
  int64_t created_at_ns = 0;
};

struct SessionRecord {
  int64_t id = 0;
  std::string site, robot;
  int64_t started_at_ns = 0;
  std::optional<int64_t> ended_at_ns;
  std::string status;     // open | closed
  int64_t frame_count = 0;  // distinct frames stored
  int64_t last_seq = 0;     // highest stored seq (0: none)
};

struct FrameRow {
  int64_t session_id = 0;
  int64_t seq = 0;
  int64_t time_unix_ns = 0;
  int64_t received_at_ns = 0;
  std::string payload;  // serialized sonomap.v1.Frame
};

struct NewSite {
  std::string name;
  std::string map;  // serialized sonomap.v1.OccupancyGridMap
  double resolution = 0, origin_x = 0, origin_y = 0;
  int64_t width = 0, height = 0;
};

class Repository {
 public:
  explicit Repository(Database& db) : db_(db) {}

  // The site called `site.name`, created with this map if new. An existing
  // site whose map differs (SHA-256 of the serialized map) is an error.
  Result<SiteRecord> FindOrCreateSite(const NewSite& site, int64_t now_ns);
  Result<std::vector<SiteRecord>> ListSites();
  Result<std::optional<SiteRecord>> FindSite(const std::string& name);

  Result<int64_t> FindOrCreateRobot(const std::string& name, int64_t now_ns);
  Result<int64_t> CreateSession(int64_t site_id, int64_t robot_id, int64_t started_at_ns, const std::string& hello);
  Status CloseSession(int64_t session_id, int64_t ended_at_ns);
  Result<std::optional<SessionRecord>> GetSession(int64_t session_id);
  Result<std::vector<SessionRecord>> ListSessions(const std::string& site);

  // Stores the frames in one transaction; a (session, seq) already stored is
  // left as it is. Returns how many were new; `inserted`, when given, gets
  // one flag per frame.
  Result<int64_t> InsertFrames(const std::vector<FrameRow>& frames, std::vector<bool>* inserted = nullptr);
  Result<int64_t> LastSeq(int64_t session_id);
  // Frames of a session in seq order (for rebuilding maps).
  Result<std::vector<FrameRow>> Frames(int64_t session_id, int64_t after_seq = 0, int64_t limit = 1000);

 private:
  Database& db_;
};

}  // namespace sonomap::storage
