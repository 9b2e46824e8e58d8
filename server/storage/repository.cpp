#include "server/storage/repository.h"

#include <zstd.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "wire/map_conversions.h"
#include "common/sha256.h"
#include "common/time.h"

namespace sonomap::storage {
namespace {

// Stored frames' payloads (migration 0007): zstd of the Frame's bytes, one
// zstd frame each, or, for frames stored before it, the bytes themselves.
// Level 3 (zstd's default): a compact frame of 3.7 KB stores in about 2.7 KB,
// at some 10 us to compress and 3 us to read back.
constexpr int64_t kPayloadRaw = 0;
constexpr int64_t kPayloadZstd = 1;
constexpr int kPayloadLevel = 3;
// A stored frame inflates to at most this (a frame is bounded far below it,
// server/net/shared_state.h): a corrupt row is an error, not an allocation.
constexpr size_t kMaxFrameBytes = 64 * 1024 * 1024;

// One context per thread, kept: ZSTD_compress and ZSTD_decompress make and
// free one per call, whose set-up (a workspace allocated and its tables
// cleared) cost more than compressing a 4 KB frame (zstd's manual: "reuse
// the context"). A thread's contexts last as long as it does.
struct ZstdContexts {
  ZSTD_CCtx* compress = ZSTD_createCCtx();
  ZSTD_DCtx* decompress = ZSTD_createDCtx();
  ZstdContexts() = default;
  ZstdContexts(const ZstdContexts&) = delete;
  ZstdContexts& operator=(const ZstdContexts&) = delete;
  ~ZstdContexts() {
    ZSTD_freeCCtx(compress);
    ZSTD_freeDCtx(decompress);
  }
};
ZstdContexts& ThreadZstd() {
  thread_local ZstdContexts contexts;
  return contexts;
}

// A frame's payload as stored and its codec: compressed, or (no context
// for want of memory, which is all that can fail into a buffer of
// ZSTD_compressBound) the bytes themselves, which read back as well.
std::pair<std::string, int64_t> StoredForm(const std::string& frame) {
  ZSTD_CCtx* context = ThreadZstd().compress;
  if (!context) return {frame, kPayloadRaw};
  std::string out(ZSTD_compressBound(frame.size()), '\0');
  const size_t size = ZSTD_compressCCtx(context, out.data(), out.size(), frame.data(), frame.size(), kPayloadLevel);
  if (ZSTD_isError(size)) return {frame, kPayloadRaw};
  out.resize(size);
  return {std::move(out), kPayloadZstd};
}

Result<std::string> StoredPayload(std::string stored, int64_t codec) {
  if (codec == kPayloadRaw) return stored;
  if (codec != kPayloadZstd) return Status::Error("a stored frame has payload_codec " + std::to_string(codec) + ", expected 0 or 1");
  const unsigned long long size = ZSTD_getFrameContentSize(stored.data(), stored.size());
  if (size == ZSTD_CONTENTSIZE_ERROR || size == ZSTD_CONTENTSIZE_UNKNOWN || size > kMaxFrameBytes)
    return Status::Error("a stored frame's payload is not a whole zstd frame of at most 64 MiB");
  ZSTD_DCtx* context = ThreadZstd().decompress;
  if (!context) return Status::Error("no memory for a zstd context to read a stored frame");
  std::string frame(static_cast<size_t>(size), '\0');
  const size_t got = ZSTD_decompressDCtx(context, frame.data(), frame.size(), stored.data(), stored.size());
  if (ZSTD_isError(got) || got != frame.size())
    return Status::Error(std::string("a stored frame's payload does not decompress: ") +
                         (ZSTD_isError(got) ? ZSTD_getErrorName(got) : "short"));
  return frame;
}

// A row's payload into `frame`; the first error is kept in `bad` (for
// ReadRows' per-row functions, which return the row itself).
void DecodePayload(std::string stored, int64_t codec, std::string& frame, Status& bad) {
  auto payload = StoredPayload(std::move(stored), codec);
  if (payload.ok()) frame = std::move(*payload);
  else if (bad.ok()) bad = payload.status();
}


constexpr const char* kSessionColumns =
    "s.id, si.name, r.name, s.started_at_ns, s.ended_at_ns, "
    "CASE WHEN s.abandoned = 1 AND s.status = 'closed' THEN 'abandoned' ELSE s.status END, "
    // An archived session's frames are counted once, from its archive
    // (the table may still hold some while the retention deletes them).
    "COALESCE(a.frame_count, (SELECT COUNT(*) FROM frames f WHERE f.session_id = s.id)), "
    "COALESCE(a.last_seq, (SELECT COALESCE(MAX(seq), 0) FROM frames f WHERE f.session_id = s.id)), s.site_id, s.closed_at_commit, "
    "a.session_id IS NOT NULL "
    "FROM sessions s JOIN sites si ON si.id = s.site_id JOIN robots r ON r.id = s.robot_id "
    "LEFT JOIN session_archives a ON a.session_id = s.id";

SessionRecord ReadSession(const Statement& st) {
  SessionRecord r;
  r.id = st.Int(0);
  r.site = st.Text(1);
  r.robot = st.Text(2);
  r.started_at_ns = st.Int(3);
  if (!st.IsNull(4)) r.ended_at_ns = st.Int(4);
  r.status = st.Text(5);
  r.frame_count = st.Int(6);
  r.last_seq = st.Int(7);
  r.site_id = st.Int(8);
  if (!st.IsNull(9)) r.closed_at_commit = st.Int(9);
  r.archived = st.Int(10) != 0;
  return r;
}

SiteRecord ReadSite(const Statement& st) {
  SiteRecord s;
  s.id = st.Int(0);
  s.name = st.Text(1);
  s.map_sha256 = st.Text(2);
  s.resolution = st.Double(3);
  s.origin_x = st.Double(4);
  s.origin_y = st.Double(5);
  s.width = st.Int(6);
  s.height = st.Int(7);
  s.created_at_ns = st.Int(8);
  return s;
}

// Every row of `st`, each made by `read`.
template <typename T, typename Read>
Result<std::vector<T>> ReadRows(Statement& st, Read read) {
  std::vector<T> out;
  while (true) {
    auto row = st.Step();
    if (!row.ok()) return row.status();
    if (!*row) return out;
    out.push_back(read(st));
  }
}

constexpr const char* kSiteColumns =
    "SELECT id, name, map_sha256, resolution, origin_x, origin_y, width, height, created_at_ns FROM sites";

}  // namespace

Result<std::optional<SiteRecord>> Repository::FindSite(const std::string& name) {
  auto st = db_.Prepare(std::string(kSiteColumns) + " WHERE name = ?");
  if (!st.ok()) return st.status();
  st->Bind(1, name);
  auto row = st->Step();
  if (!row.ok()) return row.status();
  if (!*row) return std::optional<SiteRecord>();
  return std::optional<SiteRecord>(ReadSite(*st));
}

Result<SiteRecord> Repository::FindOrCreateSite(const NewSite& site, int64_t now_ns) {
  const std::string sha = Sha256Hex(site.map);
  auto existing = FindSite(site.name);
  if (!existing.ok()) return existing.status();
  if (*existing) {
    if ((*existing)->map_sha256 != sha)
      return Status::Error("site \"" + site.name + "\": the prior map differs from the site's (sha256 " +
                           sha.substr(0, 12) + "... vs " + (*existing)->map_sha256.substr(0, 12) + "...)");
    return **existing;
  }
  auto st = db_.Prepare(
      "INSERT INTO sites (name, map_sha256, resolution, origin_x, origin_y, width, height, map, created_at_ns) "
      "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)");
  if (!st.ok()) return st.status();
  st->Bind(1, site.name).Bind(2, sha).Bind(3, site.resolution).Bind(4, site.origin_x).Bind(5, site.origin_y);
  st->Bind(6, site.width).Bind(7, site.height).BindBlob(8, site.map).Bind(9, now_ns);
  if (auto done = st->Step(); !done.ok()) return done.status();
  auto created = FindSite(site.name);
  if (!created.ok()) return created.status();
  return **created;
}

Result<std::vector<SiteRecord>> Repository::ListSites() {
  auto st = db_.Prepare(std::string(kSiteColumns) + " ORDER BY name");
  if (!st.ok()) return st.status();
  return ReadRows<SiteRecord>(*st, ReadSite);
}

Result<int64_t> Repository::FindOrCreateRobot(const std::string& name, int64_t now_ns) {
  auto insert = db_.Prepare("INSERT OR IGNORE INTO robots (name, created_at_ns) VALUES (?, ?)");
  if (!insert.ok()) return insert.status();
  insert->Bind(1, name).Bind(2, now_ns);
  if (auto done = insert->Step(); !done.ok()) return done.status();
  auto find = db_.Prepare("SELECT id FROM robots WHERE name = ?");
  if (!find.ok()) return find.status();
  find->Bind(1, name);
  auto row = find->Step();
  if (!row.ok()) return row.status();
  return find->Int(0);
}

Result<int64_t> Repository::CreateSession(int64_t site_id, int64_t robot_id, int64_t started_at_ns,
                                          const std::string& hello, int64_t now_ns) {
  if (now_ns < 0) now_ns = ToUnixNanos(UnixClock::now());
  auto st = db_.Prepare(
      "INSERT INTO sessions (site_id, robot_id, started_at_ns, status, hello, last_activity_ns) "
      "VALUES (?, ?, ?, 'open', ?, ?)");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, robot_id).Bind(3, started_at_ns).BindBlob(4, hello).Bind(5, now_ns);
  if (auto done = st->Step(); !done.ok()) return done.status();
  return static_cast<int64_t>(db_.LastInsertRowId());
}

Status Repository::TouchSession(int64_t session_id, int64_t now_ns, bool reopen) {
  auto st = db_.Prepare(
      "UPDATE sessions SET last_activity_ns = MAX(last_activity_ns, ?1), "
      "  status = CASE WHEN abandoned = 1 THEN 'open' ELSE status END, "
      "  ended_at_ns = CASE WHEN abandoned = 1 THEN NULL ELSE ended_at_ns END, abandoned = 0 "
      "WHERE id = ?2 AND (status = 'open' OR (?3 AND abandoned = 1))");
  if (!st.ok()) return st.status();
  st->Bind(1, now_ns).Bind(2, session_id).Bind(3, int64_t{reopen ? 1 : 0});
  return st->Step().status();
}

Result<std::vector<int64_t>> Repository::AbandonIdleSessions(int64_t cutoff_ns, const std::vector<int64_t>& live) {
  auto st = db_.Prepare("SELECT id, last_activity_ns FROM sessions WHERE status = 'open' AND last_activity_ns < ?");
  if (!st.ok()) return st.status();
  st->Bind(1, cutoff_ns);
  std::vector<std::pair<int64_t, int64_t>> idle;
  while (true) {
    auto row = st->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    if (std::find(live.begin(), live.end(), st->Int(0)) == live.end()) idle.emplace_back(st->Int(0), st->Int(1));
  }
  std::vector<int64_t> closed;
  for (const auto& [id, last] : idle) {
    // Ended when last heard from; the close is a session end in the feed.
    auto commit = CloseSession(id, last);
    if (!commit.ok()) return commit.status();
    auto mark = db_.Prepare("UPDATE sessions SET abandoned = 1 WHERE id = ?");
    if (!mark.ok()) return mark.status();
    mark->Bind(1, id);
    SONOMAP_RETURN_IF_ERROR(mark->Step().status());
    closed.push_back(id);
  }
  return closed;
}

Result<int64_t> Repository::NextCommitId() {
  if (next_commit_id_ == 0) {
    auto last = LastCommitId();
    if (!last.ok()) return last.status();
    next_commit_id_ = *last + 1;
  }
  return next_commit_id_;
}

Result<int64_t> Repository::LastCommitId() {
  if (next_commit_id_ > 0) return next_commit_id_ - 1;
  auto st = db_.Prepare(
      "SELECT MAX((SELECT COALESCE(MAX(commit_id), 0) FROM frames), "
      "(SELECT COALESCE(MAX(closed_at_commit), 0) FROM sessions), "
      "(SELECT COALESCE(MAX(last_commit), 0) FROM session_archives))");
  if (!st.ok()) return st.status();
  auto row = st->Step();
  if (!row.ok()) return row.status();
  return st->Int(0);
}

Result<int64_t> Repository::CloseSession(int64_t session_id, int64_t ended_at_ns) {
  auto commit = NextCommitId();
  if (!commit.ok()) return commit.status();
  auto st = db_.Prepare(
      "UPDATE sessions SET status = 'closed', ended_at_ns = ?, closed_at_commit = ? WHERE id = ? AND status = 'open'");
  if (!st.ok()) return st.status();
  st->Bind(1, ended_at_ns).Bind(2, *commit).Bind(3, session_id);
  if (auto done = st->Step(); !done.ok()) return done.status();
  if (db_.Changes() != 1)
    return Status::Error("session " + std::to_string(session_id) + ": no such open session");
  ++next_commit_id_;
  return *commit;
}

Result<std::optional<SessionRecord>> Repository::GetSession(int64_t session_id) {
  auto st = db_.Prepare(std::string("SELECT ") + kSessionColumns + " WHERE s.id = ?");
  if (!st.ok()) return st.status();
  st->Bind(1, session_id);
  auto row = st->Step();
  if (!row.ok()) return row.status();
  if (!*row) return std::optional<SessionRecord>();
  return std::optional<SessionRecord>(ReadSession(*st));
}

Result<std::vector<SessionRecord>> Repository::ListSessions(const std::string& site) {
  auto st = db_.Prepare(std::string("SELECT ") + kSessionColumns + " WHERE si.name = ? ORDER BY s.id");
  if (!st.ok()) return st.status();
  st->Bind(1, site);
  return ReadRows<SessionRecord>(*st, ReadSession);
}

Result<int64_t> Repository::InsertFrames(std::vector<FrameRow>& frames, std::vector<FrameOutcome>* outcomes) {
  if (outcomes) outcomes->clear();
  auto first = NextCommitId();
  if (!first.ok()) return first.status();
  SONOMAP_RETURN_IF_ERROR(db_.Exec("BEGIN IMMEDIATE"));
  auto st = db_.Prepare(
      "INSERT OR IGNORE INTO frames (session_id, seq, time_unix_ns, received_at_ns, payload, commit_id, payload_codec) "
      "VALUES (?, ?, ?, ?, ?, ?, ?)");
  auto stored = db_.Prepare("SELECT payload, payload_codec FROM frames WHERE session_id = ? AND seq = ?");
  if (!st.ok() || !stored.ok()) {
    (void)db_.Exec("ROLLBACK");
    return st.ok() ? stored.status() : st.status();
  }
  int64_t inserted = 0, next = *first;
  for (FrameRow& f : frames) {
    auto [payload, codec] = StoredForm(f.payload);
    st->Bind(1, f.session_id).Bind(2, f.seq).Bind(3, f.time_unix_ns).Bind(4, f.received_at_ns).BindBlob(5, payload);
    st->Bind(6, next).Bind(7, codec);
    auto done = st->Step();
    if (!done.ok()) {
      (void)db_.Exec("ROLLBACK");
      return done.status();
    }
    const int changed = db_.Changes();
    f.commit_id = changed > 0 ? next++ : 0;
    inserted += changed;
    FrameOutcome outcome = changed > 0 ? FrameOutcome::kStored : FrameOutcome::kDuplicate;
    if (changed == 0) {  // a resend is harmless only when it is the same frame
      // Compared as the Frame's bytes: a zstd of another version may
      // compress the same frame differently.
      stored->Bind(1, f.session_id).Bind(2, f.seq);
      auto row = stored->Step();
      if (!row.ok()) {
        (void)db_.Exec("ROLLBACK");
        return row.status();
      }
      if (*row) {
        auto earlier = StoredPayload(stored->Blob(0), stored->Int(1));
        if (!earlier.ok()) {
          (void)db_.Exec("ROLLBACK");
          return earlier.status();
        }
        if (*earlier != f.payload) outcome = FrameOutcome::kConflict;
      }
      stored->Reset();
    }
    if (outcomes) outcomes->push_back(outcome);
    st->Reset();
  }
  // The sessions' idle clocks: the latest receive time of each in the batch.
  std::vector<std::pair<int64_t, int64_t>> activity;
  for (const FrameRow& f : frames) {
    auto it = std::find_if(activity.begin(), activity.end(), [&](const auto& a) { return a.first == f.session_id; });
    if (it == activity.end()) activity.emplace_back(f.session_id, f.received_at_ns);
    else it->second = std::max(it->second, f.received_at_ns);
  }
  auto touch = db_.Prepare("UPDATE sessions SET last_activity_ns = MAX(last_activity_ns, ?) WHERE id = ?");
  if (!touch.ok()) {
    (void)db_.Exec("ROLLBACK");
    return touch.status();
  }
  for (const auto& [session, at] : activity) {
    touch->Bind(1, at).Bind(2, session);
    if (auto done = touch->Step(); !done.ok()) {
      (void)db_.Exec("ROLLBACK");
      return done.status();
    }
    touch->Reset();
  }
  SONOMAP_RETURN_IF_ERROR(db_.Exec("COMMIT"));
  next_commit_id_ = next;
  return inserted;
}

Result<std::vector<FeedItem>> Repository::FeedAfter(int64_t after, int64_t limit, std::optional<int64_t> site_id) {
  auto st = db_.Prepare(
      "SELECT commit_id, site_id, session_id, robot, is_end, seq, payload, received_at_ns, codec FROM ("
      " SELECT f.commit_id AS commit_id, s.site_id AS site_id, f.session_id AS session_id, r.name AS robot,"
      "        0 AS is_end, f.seq AS seq, f.payload AS payload, f.received_at_ns AS received_at_ns,"
      "        f.payload_codec AS codec"
      "   FROM frames f JOIN sessions s ON s.id = f.session_id JOIN robots r ON r.id = s.robot_id"
      "  WHERE f.commit_id > ?1 AND (?2 IS NULL OR s.site_id = ?2)"
      "    AND NOT EXISTS (SELECT 1 FROM session_archives a WHERE a.session_id = f.session_id)"
      " UNION ALL"
      " SELECT s.closed_at_commit, s.site_id, s.id, r.name, 1, 0, NULL, 0, 0"
      "   FROM sessions s JOIN robots r ON r.id = s.robot_id"
      "  WHERE s.closed_at_commit > ?1 AND (?2 IS NULL OR s.site_id = ?2))"
      " ORDER BY commit_id LIMIT ?3");
  if (!st.ok()) return st.status();
  st->Bind(1, after);
  if (site_id) st->Bind(2, *site_id);
  else st->BindNull(2);
  st->Bind(3, limit);
  Status bad;
  auto items = ReadRows<FeedItem>(*st, [&bad](const Statement& row) {
    FeedItem item{row.Int(0), row.Int(1), row.Int(2), row.Text(3), row.Int(4) != 0, row.Int(5), {}, row.Int(7)};
    if (!item.end) DecodePayload(row.Blob(6), row.Int(8), item.payload, bad);
    return item;
  });
  if (!bad.ok()) return bad;
  return items;
}

Result<std::vector<std::pair<int64_t, int64_t>>> Repository::SitesWithItemsAfter(int64_t after) {
  auto st = db_.Prepare(
      "SELECT site_id, MAX(commit_id) FROM ("
      " SELECT s.site_id AS site_id, f.commit_id AS commit_id"
      "   FROM frames f JOIN sessions s ON s.id = f.session_id WHERE f.commit_id > ?1"
      " UNION ALL"
      " SELECT site_id, closed_at_commit FROM sessions WHERE closed_at_commit > ?1)"
      " GROUP BY site_id ORDER BY site_id");
  if (!st.ok()) return st.status();
  st->Bind(1, after);
  return ReadRows<std::pair<int64_t, int64_t>>(*st, [](const Statement& row) { return std::pair{row.Int(0), row.Int(1)}; });
}

Result<std::string> Repository::SiteMap(int64_t site_id) {
  auto st = db_.Prepare("SELECT map FROM sites WHERE id = ?");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id);
  auto row = st->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::Error("site " + std::to_string(site_id) + ": no such site");
  return st->Blob(0);
}

Result<OccupancyGrid> Repository::SiteGrid(int64_t site_id) {
  auto bytes = SiteMap(site_id);
  if (!bytes.ok()) return bytes.status();
  v1::OccupancyGridMap proto;
  if (!proto.ParseFromString(*bytes)) return Status::Error("site " + std::to_string(site_id) + ": the stored prior map does not parse");
  return FromProto(proto);
}

Result<std::vector<SiteRecord>> Repository::SitesById() {
  auto st = db_.Prepare(std::string(kSiteColumns) + " ORDER BY id");
  if (!st.ok()) return st.status();
  return ReadRows<SiteRecord>(*st, ReadSite);
}

Result<std::optional<EngineRecord>> Repository::LoadEngine(int64_t site_id, const std::string& engine) {
  auto st = db_.Prepare("SELECT watermark, state FROM engine_state WHERE site_id = ? AND engine = ?");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, engine);
  auto row = st->Step();
  if (!row.ok()) return row.status();
  if (!*row) return std::optional<EngineRecord>();
  EngineRecord record{st->Int(0), st->Blob(1), {}};
  auto cells = db_.Prepare("SELECT cell, data FROM engine_cells WHERE site_id = ? AND engine = ? ORDER BY cell");
  if (!cells.ok()) return cells.status();
  cells->Bind(1, site_id).Bind(2, engine);
  auto rows = ReadRows<std::pair<int64_t, std::string>>(*cells, [](const Statement& r) {
    return std::pair<int64_t, std::string>{r.Int(0), r.Blob(1)};
  });
  if (!rows.ok()) return rows.status();
  record.cells = std::move(rows).value();
  return std::optional<EngineRecord>(std::move(record));
}

Status Repository::SaveEngine(int64_t site_id, const std::string& engine, int64_t watermark, const std::string& state,
                              const std::vector<std::pair<int64_t, std::string>>& cells) {
  auto put = db_.Prepare("INSERT OR REPLACE INTO engine_cells (site_id, engine, cell, data) VALUES (?, ?, ?, ?)");
  if (!put.ok()) return put.status();
  auto erase = db_.Prepare("DELETE FROM engine_cells WHERE site_id = ? AND engine = ? AND cell = ?");
  if (!erase.ok()) return erase.status();
  for (const auto& [cell, data] : cells) {
    Statement& st = data.empty() ? *erase : *put;
    st.Bind(1, site_id).Bind(2, engine).Bind(3, cell);
    if (!data.empty()) st.BindBlob(4, data);
    if (auto done = st.Step(); !done.ok()) return done.status();
    st.Reset();
  }
  auto st = db_.Prepare("INSERT OR REPLACE INTO engine_state (site_id, engine, watermark, state) VALUES (?, ?, ?, ?)");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, engine).Bind(3, watermark).BindBlob(4, state);
  if (auto done = st->Step(); !done.ok()) return done.status();
  return OkStatus();
}

Status Repository::DeleteEngines(int64_t site_id) {
  for (const char* sql : {"DELETE FROM engine_cells WHERE site_id = ?", "DELETE FROM engine_state WHERE site_id = ?",
                          "DELETE FROM session_seen_cells WHERE site_id = ?", "DELETE FROM session_sources WHERE site_id = ?",
                          "DELETE FROM site_source_history WHERE site_id = ?"}) {
    auto st = db_.Prepare(sql);
    if (!st.ok()) return st.status();
    st->Bind(1, site_id);
    if (auto done = st->Step(); !done.ok()) return done.status();
  }
  return OkStatus();
}

Status Repository::AddSeenCells(int64_t site_id, const std::string& engine, int64_t session_id,
                                const std::vector<SeenCell>& cells) {
  // min() of SQL is NULL when either is: a look that heard anything stays so.
  auto st = db_.Prepare(
      "INSERT INTO session_seen_cells (site_id, engine, session_id, cell, least_level_db) VALUES (?, ?, ?, ?, ?) "
      "ON CONFLICT (site_id, engine, session_id, cell) DO UPDATE SET least_level_db = min(least_level_db, "
      "excluded.least_level_db)");
  if (!st.ok()) return st.status();
  for (const SeenCell& cell : cells) {
    st->Bind(1, site_id).Bind(2, engine).Bind(3, session_id).Bind(4, cell.cell);
    if (cell.least_level_db && std::isfinite(*cell.least_level_db)) st->Bind(5, *cell.least_level_db);
    else st->BindNull(5);
    if (auto done = st->Step(); !done.ok()) return done.status();
    st->Reset();
  }
  return OkStatus();
}

Result<std::vector<Repository::SeenCell>> Repository::SeenCells(int64_t site_id, const std::string& engine,
                                                                int64_t session_id) {
  auto st = db_.Prepare(
      "SELECT cell, least_level_db FROM session_seen_cells WHERE site_id = ? AND engine = ? AND session_id = ? "
      "ORDER BY cell");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, engine).Bind(3, session_id);
  return ReadRows<SeenCell>(*st, [](const Statement& row) {
    return SeenCell{row.Int(0), row.IsNull(1) ? std::nullopt : std::optional<double>(row.Double(1))};
  });
}

Status Repository::SaveSessionSources(int64_t site_id, const std::string& engine, int64_t session_id, int64_t commit_id,
                                      const std::string& sources_json) {
  auto st = db_.Prepare(
      "INSERT OR REPLACE INTO session_sources (site_id, engine, session_id, commit_id, sources) VALUES (?, ?, ?, ?, ?)");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, engine).Bind(3, session_id).Bind(4, commit_id).Bind(5, sources_json);
  if (auto done = st->Step(); !done.ok()) return done.status();
  return OkStatus();
}

Result<std::vector<std::pair<int64_t, std::string>>> Repository::SessionSources(int64_t site_id, const std::string& engine) {
  auto st = db_.Prepare("SELECT session_id, sources FROM session_sources WHERE site_id = ? AND engine = ? ORDER BY session_id");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, engine);
  return ReadRows<std::pair<int64_t, std::string>>(*st, [](const Statement& row) {
    return std::pair<int64_t, std::string>(row.Int(0), row.Text(1));
  });
}

Status Repository::SaveSourceHistory(int64_t site_id, const SourceHistoryRow& row) {
  auto st = db_.Prepare("INSERT OR REPLACE INTO site_source_history (site_id, commit_id, next_due_ns, sources) VALUES (?, ?, ?, ?)");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, row.commit_id).Bind(3, row.next_due_ns).Bind(4, row.sources_json);
  if (auto done = st->Step(); !done.ok()) return done.status();
  return OkStatus();
}

Result<std::vector<Repository::SourceHistoryRow>> Repository::SourceHistory(int64_t site_id, int64_t first_commit,
                                                                             int64_t last_commit) {
  auto st = db_.Prepare(
      "SELECT commit_id, next_due_ns, sources FROM site_source_history WHERE site_id = ?1 AND commit_id BETWEEN "
      "(SELECT COALESCE(MAX(commit_id), ?2) FROM site_source_history WHERE site_id = ?1 AND commit_id < ?2) AND ?3 "
      "ORDER BY commit_id");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, first_commit).Bind(3, last_commit);
  return ReadRows<SourceHistoryRow>(*st, [](const Statement& row) {
    return SourceHistoryRow{row.Int(0), row.Int(1), row.Text(2)};
  });
}

Result<std::optional<Repository::SourceHistoryRow>> Repository::LastSourceHistory(int64_t site_id) {
  auto st = db_.Prepare("SELECT commit_id, next_due_ns FROM site_source_history WHERE site_id = ? ORDER BY commit_id DESC LIMIT 1");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id);
  auto rows = ReadRows<SourceHistoryRow>(*st, [](const Statement& row) { return SourceHistoryRow{row.Int(0), row.Int(1), {}}; });
  if (!rows.ok()) return rows.status();
  if (rows->empty()) return std::optional<SourceHistoryRow>();
  return std::optional<SourceHistoryRow>(rows->front());
}

Result<std::string> Repository::SessionHello(int64_t session_id) {
  auto st = db_.Prepare("SELECT hello FROM sessions WHERE id = ?");
  if (!st.ok()) return st.status();
  st->Bind(1, session_id);
  auto row = st->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::Error("session " + std::to_string(session_id) + ": no such session");
  return st->Blob(0);
}

Result<std::string> Repository::SiteParameters(int64_t site_id) {
  auto st = db_.Prepare("SELECT parameters FROM sites WHERE id = ?");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id);
  auto row = st->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::Error("site " + std::to_string(site_id) + ": no such site");
  return st->Text(0);
}

Status Repository::SetSiteParameters(int64_t site_id, const std::string& parameters_json) {
  auto st = db_.Prepare("UPDATE sites SET parameters = ? WHERE id = ?");
  if (!st.ok()) return st.status();
  st->Bind(1, parameters_json).Bind(2, site_id);
  if (auto done = st->Step(); !done.ok()) return done.status();
  if (db_.Changes() != 1) return Status::Error("site " + std::to_string(site_id) + ": no such site");
  return OkStatus();
}

Result<int64_t> Repository::LastSeq(int64_t session_id) {
  auto st = db_.Prepare("SELECT COALESCE(MAX(seq), 0) FROM frames WHERE session_id = ?");
  if (!st.ok()) return st.status();
  st->Bind(1, session_id);
  auto row = st->Step();
  if (!row.ok()) return row.status();
  return st->Int(0);
}

Result<std::vector<FrameRow>> Repository::Frames(int64_t session_id, int64_t after_seq, int64_t limit) {
  auto st = db_.Prepare(
      "SELECT seq, time_unix_ns, received_at_ns, payload, COALESCE(commit_id, 0), payload_codec FROM frames "
      "WHERE session_id = ? AND seq > ? ORDER BY seq LIMIT ?");
  if (!st.ok()) return st.status();
  st->Bind(1, session_id).Bind(2, after_seq).Bind(3, limit);
  Status bad;
  auto rows = ReadRows<FrameRow>(*st, [session_id, &bad](const Statement& row) {
    FrameRow frame{session_id, row.Int(0), row.Int(1), row.Int(2), {}, row.Int(4)};
    DecodePayload(row.Blob(3), row.Int(5), frame.payload, bad);
    return frame;
  });
  if (!bad.ok()) return bad;
  return rows;
}

std::string EncodeCommitIds(const std::vector<int64_t>& ids) {
  std::string out;
  out.reserve(ids.size() * 2);
  int64_t previous = 0;
  for (const int64_t id : ids) {
    uint64_t step = static_cast<uint64_t>(id - previous);
    previous = id;
    do {
      const uint8_t low = step & 0x7f;
      step >>= 7;
      out.push_back(static_cast<char>(step ? (low | 0x80) : low));
    } while (step);
  }
  return out;
}

Result<std::vector<int64_t>> DecodeCommitIds(const std::string& bytes, int64_t count) {
  std::vector<int64_t> ids;
  ids.reserve(static_cast<size_t>(std::max<int64_t>(0, count)));
  int64_t previous = 0;
  size_t at = 0;
  while (at < bytes.size()) {
    uint64_t step = 0;
    int shift = 0;
    while (true) {
      if (at >= bytes.size() || shift > 56) return Status::Error("an archive's commit_ids are cut short or corrupt");
      const uint8_t b = static_cast<uint8_t>(bytes[at++]);
      step |= static_cast<uint64_t>(b & 0x7f) << shift;
      shift += 7;
      if (!(b & 0x80)) break;
    }
    if (step == 0 || step > static_cast<uint64_t>(std::numeric_limits<int64_t>::max() - previous))
      return Status::Error("an archive's commit_ids do not increase");
    previous += static_cast<int64_t>(step);
    ids.push_back(previous);
  }
  if (static_cast<int64_t>(ids.size()) != count)
    return Status::Error("an archive holds " + std::to_string(count) + " frames and " + std::to_string(ids.size()) + " commit_ids");
  return ids;
}

Result<std::vector<SessionRecord>> Repository::SessionsToArchive(int64_t site_id, int64_t heard_before_ns,
                                                                 int64_t after_session_id, int64_t limit) {
  auto st = db_.Prepare(std::string("SELECT ") + kSessionColumns +
                        " WHERE s.site_id = ? AND s.status = 'closed' AND s.closed_at_commit IS NOT NULL AND a.session_id IS NULL"
                        " AND s.last_activity_ns < ? AND s.id > ?"
                        " AND EXISTS (SELECT 1 FROM frames f WHERE f.session_id = s.id) ORDER BY s.id LIMIT ?");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, heard_before_ns).Bind(3, after_session_id).Bind(4, limit);
  return ReadRows<SessionRecord>(*st, ReadSession);
}

Status Repository::AddSessionArchive(const SessionArchive& a) {
  auto st = db_.Prepare(
      "INSERT INTO session_archives (session_id, site_id, path, frame_count, last_seq, first_commit, last_commit, commit_ids, "
      "bytes, sha256, archived_at_ns) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
  if (!st.ok()) return st.status();
  st->Bind(1, a.session_id).Bind(2, a.site_id).Bind(3, a.path).Bind(4, a.frame_count).Bind(5, a.last_seq);
  st->Bind(6, a.first_commit).Bind(7, a.last_commit).BindBlob(8, a.commit_ids).Bind(9, a.bytes).Bind(10, a.sha256);
  st->Bind(11, a.archived_at_ns);
  return st->Step().status();
}

Result<int64_t> Repository::DeleteArchivedFrames(int64_t session_id, int64_t limit) {
  auto st = db_.Prepare(
      "DELETE FROM frames WHERE commit_id IN (SELECT commit_id FROM frames WHERE session_id = ?1 "
      "AND EXISTS (SELECT 1 FROM session_archives a WHERE a.session_id = ?1) LIMIT ?2)");
  if (!st.ok()) return st.status();
  st->Bind(1, session_id).Bind(2, limit);
  if (auto done = st->Step(); !done.ok()) return done.status();
  return static_cast<int64_t>(db_.Changes());
}

Result<std::vector<int64_t>> Repository::ArchivedSessionsWithFrames() {
  auto st = db_.Prepare(
      "SELECT a.session_id FROM session_archives a WHERE EXISTS (SELECT 1 FROM frames f WHERE f.session_id = a.session_id) "
      "ORDER BY a.session_id");
  if (!st.ok()) return st.status();
  return ReadRows<int64_t>(*st, [](const Statement& row) { return row.Int(0); });
}

namespace {
constexpr const char* kArchiveColumns =
    "SELECT session_id, site_id, path, frame_count, last_seq, first_commit, last_commit, "
    "CASE WHEN ?9 THEN commit_ids ELSE x'' END, bytes, sha256, archived_at_ns FROM session_archives";
SessionArchive ReadArchive(const Statement& row) {
  return {row.Int(0), row.Int(1), row.Text(2), row.Int(3), row.Int(4), row.Int(5), row.Int(6), row.Blob(7), row.Int(8), row.Text(9),
          row.Int(10)};
}
}  // namespace

Result<std::vector<SessionArchive>> Repository::SiteArchives(int64_t site_id, int64_t after_commit, bool with_commit_ids) {
  auto st = db_.Prepare(std::string(kArchiveColumns) + " WHERE site_id = ?1 AND last_commit > ?2 ORDER BY first_commit");
  if (!st.ok()) return st.status();
  st->Bind(1, site_id).Bind(2, after_commit).Bind(9, int64_t{with_commit_ids ? 1 : 0});
  return ReadRows<SessionArchive>(*st, ReadArchive);
}

Result<std::optional<SessionArchive>> Repository::GetSessionArchive(int64_t session_id) {
  auto st = db_.Prepare(std::string(kArchiveColumns) + " WHERE session_id = ?1");
  if (!st.ok()) return st.status();
  st->Bind(1, session_id).Bind(9, int64_t{1});
  auto row = st->Step();
  if (!row.ok()) return row.status();
  if (!*row) return std::optional<SessionArchive>();
  return std::optional<SessionArchive>(ReadArchive(*st));
}

Result<int64_t> Repository::IncrementalVacuum(int64_t pages) {
  SONOMAP_RETURN_IF_ERROR(db_.Exec("PRAGMA incremental_vacuum(" + std::to_string(std::max<int64_t>(1, pages)) + ")"));
  return FreePages();
}

Result<bool> Repository::VacuumsIncrementally() {
  auto st = db_.Prepare("PRAGMA auto_vacuum");
  if (!st.ok()) return st.status();
  auto row = st->Step();
  if (!row.ok()) return row.status();
  return *row && st->Int(0) == 2;
}

Result<int64_t> Repository::FreePages() {
  auto st = db_.Prepare("PRAGMA freelist_count");
  if (!st.ok()) return st.status();
  auto row = st->Step();
  if (!row.ok()) return row.status();
  return st->Int(0);
}

}  // namespace sonomap::storage
