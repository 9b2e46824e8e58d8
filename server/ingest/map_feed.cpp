// The mapping feed in one file (about 700 lines): the dispatcher and the
// site lanes share one mutex and the lanes' state, and the order of a lane's
// steps (apply, store, answer the waiters, rebuild) is the feed's contract
// (map_feed.h), which reads best in one place.
#include "server/ingest/map_feed.h"

#include "common/log.h"

#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "common/time.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "wire/sensor_conversions.h"
#include "mapping/map_source_json.h"
#include "mapping/source_fusion.h"

namespace sonomap::ingest {
namespace {
double ThreadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}
int64_t NowNs() { return ToUnixNanos(UnixClock::now()); }
constexpr int64_t kEverything = std::numeric_limits<int64_t>::max();
}  // namespace

Result<std::unique_ptr<MapFeed>> MapFeed::Start(std::unique_ptr<storage::Database> db, MapFeedOptions options) {
  std::unique_ptr<MapFeed> feed(new MapFeed(std::move(db), std::move(options)));
  auto last = feed->repository_.LastCommitId();
  if (!last.ok()) return last.status();
  feed->committed_ = feed->discovered_ = *last;
  if (feed->options_.factory) {
    auto sites = feed->repository_.SitesById();
    if (!sites.ok()) return sites.status();
    std::unique_lock<std::mutex> lock(feed->mutex_);
    // Every stored site catches up to what is committed, from its own
    // watermarks; Start returns once each has loaded its stored state, so
    // the stored sources are served from the first request on.
    for (const auto& s : *sites) feed->LaneFor(s.id).target = *last;
    feed->wake_.wait(lock, [&] {
      return std::all_of(feed->lanes_.begin(), feed->lanes_.end(), [](const auto& l) { return l.second->loaded; });
    });
  }
  feed->thread_ = std::thread([f = feed.get()] { f->Loop(); });
  return feed;
}

MapFeed::MapFeed(std::unique_ptr<storage::Database> db, MapFeedOptions options)
    : db_(std::move(db)), repository_(*db_), options_(std::move(options)) {}

MapFeed::~MapFeed() { Stop(true); }

void MapFeed::Notify(int64_t commit_id) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    committed_ = std::max(committed_, commit_id);
  }
  wake_.notify_all();
}

void MapFeed::WhenApplied(int64_t commit_id, std::function<void()> done) { WhenApplied(commit_id, 0, std::move(done)); }

void MapFeed::WhenApplied(int64_t commit_id, int64_t site_id, std::function<void()> done) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    committed_ = std::max(committed_, commit_id);
    waiters_.push_back({commit_id, site_id, std::move(done)});
    waiters_changed_ = true;
  }
  wake_.notify_all();
}

void MapFeed::Rebuild(int64_t site_id, std::function<void(const Status&)> done) {
  Rebuild(RebuildRequest{site_id, std::nullopt, nullptr, std::move(done)});
}

void MapFeed::Rebuild(RebuildRequest request) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!stopping_ && options_.factory) {
      Lane& lane = LaneFor(request.site_id);
      lane.rebuild_requests.push_back(std::move(request));
      lane.wake.notify_one();
      return;
    }
  }
  if (request.done)
    request.done(Status::Error(options_.factory ? "the server is stopping" : "this server keeps no maps"));
}

void MapFeed::SetItemListener(ItemListener listener) {
  std::lock_guard<std::mutex> lock(mutex_);
  item_listener_ = std::move(listener);
}

void MapFeed::Stop(bool flush) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopped_) return;
    stopped_ = stopping_ = true;
    flush_on_stop_ = flush;
  }
  cancel_rebuilds_ = true;
  // The dispatcher first: it hands the last commits to their lanes (with
  // flush) before the lanes are told to end.
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  std::vector<Lane*> lanes;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    lanes_stopping_ = true;
    for (auto& [id, lane] : lanes_) {
      lanes.push_back(lane.get());
      lane->wake.notify_all();
    }
  }
  for (Lane* lane : lanes)
    if (lane->thread.joinable()) lane->thread.join();
  if (flush) AnswerWaiters();
}

std::optional<mapping::MapSnapshot> MapFeed::Sources(int64_t site_id, const std::string& engine) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = published_.find({site_id, engine});
  if (it == published_.end()) return std::nullopt;
  return it->second;
}

bool MapFeed::Query(int64_t site_id, const std::string& engine, EngineQuery fn, std::chrono::milliseconds timeout) {
  auto done = std::make_shared<std::promise<void>>();
  auto ready = done->get_future();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_) return false;
    if (options_.factory) {
      Lane& lane = LaneFor(site_id);
      lane.queries.push_back({engine, std::move(fn), std::move(done)});
      lane.wake.notify_one();
    }
  }
  if (!options_.factory) {  // no engines anywhere
    fn(nullptr);
    return true;
  }
  if (ready.wait_for(timeout) != std::future_status::ready) return false;
  try {
    ready.get();  // a promise dropped unset (the feed ended) throws
    return true;
  } catch (const std::future_error&) {
    return false;
  }
}

void MapFeed::RunQueries(Lane& lane) {
  std::deque<PendingQuery> queries;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queries.swap(lane.queries);
  }
  for (auto& q : queries) {
    const mapping::MappingEngine* engine = nullptr;
    for (const auto& slot : lane.engines)
      if (slot.engine->name() == q.engine) engine = slot.engine.get();
    try {
      q.fn(engine);
    } catch (const std::exception& ex) {
      LogError("query_failed", std::string("mapping feed: a query failed: ") + ex.what());
    }
    q.done->set_value();
  }
}

int64_t MapFeed::Everywhere(int64_t Lane::*position) const {
  int64_t at = discovered_;
  for (const auto& [id, lane] : lanes_)
    if (!lane->loaded || (*lane).*position < lane->target) at = std::min(at, lane->loaded ? (*lane).*position : 0);
  return at;
}

std::string MapFeed::ArchiveDir() const {
  return options_.archive_dir.empty() ? storage::DefaultArchiveDir(db_->path()) : options_.archive_dir;
}

bool MapFeed::Stored(int64_t site_id, int64_t commit_id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return StoredOn(site_id, commit_id);
}

bool MapFeed::StoredOn(int64_t site_id, int64_t commit_id) const {
  if (discovered_ < commit_id) return false;
  const auto it = lanes_.find(site_id);
  if (it == lanes_.end()) return true;  // no lane: the site has no items to map
  const Lane& lane = *it->second;
  return lane.loaded && lane.stored >= std::min(commit_id, lane.target);
}

MapFeedStats MapFeed::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  MapFeedStats s;
  s.committed = committed_;
  s.applied = Everywhere(&Lane::applied);
  s.stored = Everywhere(&Lane::stored);
  for (const auto& [id, lane] : lanes_) {
    s.frames_applied += lane->frames_applied;
    s.sessions_ended += lane->sessions_ended;
    s.engine_errors += lane->engine_errors;
    s.stores += lane->stores;
    s.rebuilds += lane->rebuilds;
    s.engine_cpu_s += lane->engine_cpu_s;
  }
  return s;
}

std::vector<MapFeedSiteStats> MapFeed::site_stats() const {
  const int64_t now = NowNs();
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<MapFeedSiteStats> out;
  for (const auto& [id, lane] : lanes_) {
    MapFeedSiteStats s;
    s.site_id = id;
    s.site = lane->name;
    s.behind = !lane->loaded || lane->applied < lane->target;
    if (s.behind) {
      const int64_t since = std::max(lane->last_received_ns, lane->behind_since_ns);
      s.lag_s = since > 0 ? 1e-9 * static_cast<double>(std::max<int64_t>(0, now - since)) : 0.0;
    }
    s.frames_applied = lane->frames_applied;
    s.engine_errors = lane->engine_errors;
    s.engine_cpu_s = lane->engine_cpu_s;
    s.rebuilding = lane->rebuilding;
    out.push_back(std::move(s));
  }
  return out;
}

MapFeed::Lane& MapFeed::LaneFor(int64_t site_id) {
  auto it = lanes_.find(site_id);
  if (it != lanes_.end()) return *it->second;
  auto lane = std::make_unique<Lane>();
  lane->site_id = site_id;
  lane->behind_since_ns = NowNs();
  Lane& ref = *lane;
  lanes_.emplace(site_id, std::move(lane));
  ref.thread = std::thread([this, &ref] { LaneLoop(ref); });
  return ref;
}

Status MapFeed::LoadSite(Lane& lane, bool fresh) {
  const int64_t site_id = lane.site_id;
  if (!lane.db) {
    auto db = storage::Database::Open(db_->path(), options_.database_options);
    if (!db.ok()) return db.status();
    lane.db = std::move(db).value();
    lane.repository = std::make_unique<storage::Repository>(*lane.db);
    lane.feed = std::make_unique<storage::SiteFeed>(*lane.repository, ArchiveDir(), site_id);
  }
  storage::Repository& repository = *lane.repository;
  std::string name;
  if (auto sites = repository.SitesById(); sites.ok())
    for (const auto& s : *sites)
      if (s.id == site_id) name = s.name;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    lane.name = name;
  }
  auto grid = repository.SiteGrid(site_id);
  if (!grid.ok()) return grid.status();
  auto parameters = repository.SiteParameters(site_id);
  if (!parameters.ok()) return parameters.status();
  lane.engines.clear();
  lane.context = {site_id, name, std::move(grid).value(), *parameters};
  auto engines = options_.factory ? options_.factory(lane.context) : std::vector<std::unique_ptr<mapping::MappingEngine>>{};
  std::vector<EngineSlot> slots(engines.size());
  lane.snapshots.clear();
  for (size_t e = 0; e < engines.size(); ++e) {
    slots[e].engine = std::move(engines[e]);
    if (fresh) continue;
    auto& engine = *slots[e].engine;
    auto record = repository.LoadEngine(site_id, engine.name());
    if (!record.ok()) return record.status();
    if (!*record) continue;
    SONOMAP_RETURN_IF_ERROR(engine.LoadState((*record)->state).WithContext("engine " + engine.name()));
    for (const auto& [key, bytes] : (*record)->cells)
      SONOMAP_RETURN_IF_ERROR(engine.LoadCell(mapping::CellKey::Unpack(key), bytes).WithContext("engine " + engine.name()));
    slots[e].watermark = (*record)->watermark;
  }
  lane.engines = std::move(slots);
  lane.history.clear();
  lane.history_due_ns = lane.history_stored_commit = 0;
  if (!fresh) {
    auto last = repository.LastSourceHistory(site_id);
    if (!last.ok()) return last.status();
    if (*last) {
      lane.history_due_ns = (*last)->next_due_ns;
      lane.history_stored_commit = (*last)->commit_id;
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& slot : lane.engines)
    published_[{site_id, slot.engine->name()}] = {slot.engine->MapSources(), slot.engine->Note()};
  return OkStatus();
}

mapping::FrameOrigin MapFeed::OriginOf(Lane& lane, const storage::FeedItem& item) {
  auto it = lane.shapes.find(item.session_id);
  if (it == lane.shapes.end()) {
    // The Hello was validated when the session opened; one that no longer
    // reads (a newer rule) leaves the engines without heights, not without frames.
    std::shared_ptr<const sensor::SessionShape> shape;
    v1::Hello hello;
    if (auto bytes = lane.repository->SessionHello(item.session_id); bytes.ok() && hello.ParseFromString(*bytes))
      if (auto parsed = sensor::ValidateHello(hello); parsed.ok())
        shape = std::make_shared<const sensor::SessionShape>(std::move(parsed).value());
    it = lane.shapes.emplace(item.session_id, std::move(shape)).first;
  }
  return {item.session_id, item.robot, it->second};
}

uint64_t MapFeed::ApplyToSite(Lane& lane, const storage::FeedItem& item, bool skip_applied) {
  uint64_t errors = 0;
  bool frame_decoded = false;
  sensor::Frame frame;
  const mapping::FrameOrigin origin = OriginOf(lane, item);
  if (!item.end) {
    // Checked again against the session's Hello, as at ingest: a frame
    // stored before a rule existed (a NaN band, say) must not reach the
    // engines, so that a rebuild repairs what it broke.
    v1::Frame proto;
    Status valid = proto.ParseFromString(item.payload) ? OkStatus() : Status::Error("the stored frame does not parse");
    if (valid.ok())
      valid = origin.shape ? sensor::ValidateFrame(proto, *origin.shape, std::numeric_limits<int64_t>::min())
                           : Status::Error("its session's Hello does not pass validation");
    frame_decoded = valid.ok();
    if (frame_decoded) {
      frame = sensor::FromProto(proto);
    } else {
      ++errors;
      if (lane.refused_sessions.insert(item.session_id).second)
        LogWarn("frame_not_mapped", "mapping feed: site \"" + lane.context.site + "\", session " + std::to_string(item.session_id) +
                                        ": frames not mapped (said once per session): " + valid.message());
    }
  }
  ItemListener listener;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    listener = item_listener_;
  }
  AppliedItem applied;
  lane.touched = true;
  const double cpu_start = ThreadCpuSeconds();
  for (size_t e = 0; e < lane.engines.size(); ++e) {
    EngineSlot& slot = lane.engines[e];
    if (skip_applied && item.commit_id <= slot.watermark) continue;  // applied before the restart
    auto& engine = *slot.engine;
    mapping::ChangeSet changed;
    Status status;
    try {
      if (item.end) status = engine.EndSession(item.session_id, changed);
      else if (frame_decoded) status = engine.AddFrame(origin, frame, changed);
    } catch (const std::exception& ex) {
      status = Status::Error(std::string("exception: ") + ex.what());
    }
    if (!status.ok()) ++errors;
    slot.watermark = item.commit_id;
    slot.dirty.Merge(changed);
    if (item.end) {
      // What the session heard, kept at its end.
      lane.snapshots.push_back({e, item.session_id, item.commit_id, mapping::SourcesToJson(engine.SessionSources(item.session_id))});
    } else if (frame_decoded) {
      mapping::SeenLevels& seen = lane.seen;
      seen.Clear();
      engine.SeenCells(origin, frame, seen);
      // In blocks (a block holds some 25 cells: reduced here, in the flat
      // index, before the session's maps are looked up), each written again
      // only when its level falls by kSeenLevelStepDb below what was written.
      const int block = mapping::SeenBlockCells(lane.context.prior_map.resolution());
      mapping::SeenLevels& blocks = lane.seen_blocks;
      blocks.Clear();
      for (const auto& [key, level] : seen.levels()) blocks.Observe(mapping::SeenBlock(key, block), level);
      if (!blocks.empty())
        mapping::KeepFallen(blocks, slot.seen_written[item.session_id], slot.session_seen[item.session_id]);
    }
    if (listener && !changed.empty()) applied.changed_engines.push_back(engine.name());
  }
  if (item.end) {
    // The fused answer of the session, from its engines' lists as stored
    // (as OfflineSite makes it), when every engine gave one now (a restart
    // that skips engines past this item stored it already).
    std::vector<mapping::EngineSources> lists;
    for (const auto& snapshot : lane.snapshots)
      if (snapshot.session_id == item.session_id && snapshot.commit_id == item.commit_id && snapshot.engine < lane.engines.size())
        if (auto parsed = mapping::SourcesFromJson(snapshot.sources_json); parsed.ok())
          lists.push_back({lane.engines[snapshot.engine].engine->name(), std::move(parsed).value(),
                           lane.engines[snapshot.engine].engine->Note().empty()});
    if (!lane.engines.empty() && lists.size() == lane.engines.size())
      lane.snapshots.push_back({lane.engines.size(), item.session_id, item.commit_id,
                                mapping::SourcesToJson(mapping::FuseSources(lists, lane.context.prior_map))});
  }
  // The site's map at this point of its history (the frames' time crossed
  // the next multiple of the interval, or a session ended), for the timeline.
  const int64_t interval_ns = static_cast<int64_t>(options_.source_history_interval_s * 1e9);
  if (interval_ns > 0 && !lane.engines.empty() && item.commit_id > lane.history_stored_commit) {
    const int64_t t_ns = frame_decoded ? std::chrono::duration_cast<std::chrono::nanoseconds>(frame.time.time_since_epoch()).count() : 0;
    if (item.end || (frame_decoded && t_ns >= lane.history_due_ns)) {
      if (!item.end) lane.history_due_ns = (t_ns / interval_ns + 1) * interval_ns;
      lane.history.push_back({item.commit_id, lane.history_due_ns, mapping::SourcesToJson(Published(lane).back().second.sources)});
    }
  }
  if (listener) {
    applied.site_id = item.site_id;
    applied.session_id = item.session_id;
    applied.commit_id = item.commit_id;
    applied.robot = item.robot;
    applied.end = item.end;
    applied.rebuild = lane.rebuilding_now;
    applied.seq = static_cast<uint64_t>(item.seq);
    applied.received_at_ns = item.received_at_ns;
    if (frame_decoded) {
      applied.pose = frame.pose;
      applied.time_unix_s = ToSeconds(frame.time.time_since_epoch());
    }
    listener(applied);
  }
  if (item.end) {
    // Its frames are over: what was kept for them goes (a resume reads its
    // Hello again).
    lane.shapes.erase(item.session_id);
    lane.refused_sessions.erase(item.session_id);
    for (auto& slot : lane.engines) slot.seen_written.erase(item.session_id);
  }
  const double cpu = ThreadCpuSeconds() - cpu_start;
  std::lock_guard<std::mutex> lock(mutex_);
  lane.engine_cpu_s += cpu;
  return errors;
}

Status MapFeed::Store(Lane& lane) {
  int64_t applied;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    applied = lane.applied;
  }
  if (lane.touched && lane.repository) {
    storage::Repository& repository = *lane.repository;
    const int64_t id = lane.site_id;
    // The sessions' seen blocks first, a session at a time, each in a
    // transaction of its own: in one with the cells they held SQLite's one
    // write lock for most of a store (160 ms on average, 520 ms at most, at
    // 200 robots), and the frame writer's commits, the acks, waited behind
    // it. Apart, nothing is lost or doubled: a row keeps the least level it
    // is given (AddSeenCells), so the rows of items a crash leaves past the
    // stored watermark are written again, alike, when those items replay.
    for (EngineSlot& slot : lane.engines)
      for (auto it = slot.session_seen.begin(); it != slot.session_seen.end(); it = slot.session_seen.erase(it)) {
        const auto& [session, blocks] = *it;
        std::vector<storage::Repository::SeenCell> rows;
        rows.reserve(blocks.size());
        for (const auto& [block, level] : blocks)
          rows.push_back({block, std::isfinite(level) ? std::optional<double>(level) : std::nullopt});
        SONOMAP_RETURN_IF_ERROR(repository.Begin());
        Status saved = repository.AddSeenCells(id, slot.engine->name(), session, rows);
        if (saved.ok()) saved = repository.Commit();
        if (!saved.ok()) {
          repository.Rollback();
          return saved;
        }
        if (const auto w = slot.seen_written.find(session); w != slot.seen_written.end())
          for (const auto& [block, level] : blocks) mapping::KeepLeast(w->second, block, level);
      }
    SONOMAP_RETURN_IF_ERROR(repository.Begin());
    for (size_t e = 0; e < lane.engines.size(); ++e) {
      EngineSlot& slot = lane.engines[e];
      const auto& engine = *slot.engine;
      std::vector<std::pair<int64_t, std::string>> cells;
      cells.reserve(slot.dirty.size());
      for (const auto& key : slot.dirty.keys()) cells.emplace_back(key.Pack(), engine.CellBytes(key));
      Status saved = repository.SaveEngine(id, engine.name(), slot.watermark, engine.StateBytes(), cells);
      for (const auto& snapshot : lane.snapshots)
        if (saved.ok() && snapshot.engine == e)
          saved = repository.SaveSessionSources(id, engine.name(), snapshot.session_id, snapshot.commit_id, snapshot.sources_json);
      if (!saved.ok()) {
        repository.Rollback();
        return saved;
      }
    }
    for (const auto& snapshot : lane.snapshots)  // the fused answers (ApplyToSite)
      if (snapshot.engine == lane.engines.size())
        if (Status saved = repository.SaveSessionSources(id, mapping::kFusedMethod, snapshot.session_id, snapshot.commit_id,
                                                         snapshot.sources_json);
            !saved.ok()) {
          repository.Rollback();
          return saved;
        }
    for (const auto& row : lane.history)
      if (Status saved = repository.SaveSourceHistory(id, row); !saved.ok()) {
        repository.Rollback();
        return saved;
      }
    SONOMAP_RETURN_IF_ERROR(repository.Commit());
    // What is durable is what REST shows: the sources of every engine.
    lane.touched = false;
    if (!lane.history.empty()) lane.history_stored_commit = lane.history.back().commit_id;
    lane.history.clear();
    for (auto& slot : lane.engines) slot.dirty.Clear();
    lane.snapshots.clear();
    auto fresh = Published(lane);
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto& [engine, sources] : fresh) published_[{id, engine}] = std::move(sources);
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    lane.stored = std::max(lane.stored, applied);
    ++lane.stores;
    waiters_changed_ = true;
  }
  wake_.notify_all();
  return OkStatus();
}

std::vector<std::pair<std::string, mapping::MapSnapshot>> MapFeed::Published(const Lane& lane) {
  std::vector<std::pair<std::string, mapping::MapSnapshot>> out;
  std::vector<mapping::EngineSources> lists;
  for (const auto& slot : lane.engines) {
    out.push_back({slot.engine->name(), {slot.engine->MapSources(), slot.engine->Note()}});
    lists.push_back({slot.engine->name(), out.back().second.sources, out.back().second.note.empty()});
  }
  if (!lane.engines.empty()) out.push_back({mapping::kFusedMethod, {mapping::FuseSources(lists, lane.context.prior_map), ""}});
  return out;
}

void MapFeed::DoRebuild(Lane& lane, const RebuildRequest& request) {
  const int64_t site_id = lane.site_id;
  const auto& progress = request.progress;
  if (!lane.repository) {
    if (request.done) request.done(Status::Error("site " + std::to_string(site_id) + ": its database connection did not open"));
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    lane.rebuilding = true;
  }
  // Everything applied so far is stored first, so the rebuild starts from a
  // consistent database; then the site's engines start empty and replay the
  // site's items up to where the lane is.
  Status status = cancel_rebuilds_ ? Status::Error("cancelled: the server is stopping") : Store(lane);
  // The archived sessions' frames are part of what is replayed: every
  // archive must be there before the maps are deleted.
  if (status.ok()) {
    auto archives = lane.repository->SiteArchives(site_id, 0, false);
    if (!archives.ok()) status = archives.status();
    for (size_t a = 0; status.ok() && a < archives->size(); ++a)
      if (Status there = storage::CheckSessionArchive((*archives)[a], ArchiveDir()); !there.ok())
        status = Status::Error("refused, the maps are unchanged: " + std::to_string(archives->size()) +
                               " archived sessions are part of the site's history, and " + there.message() +
                               " (restore the archive folder, or give the server its --archive-dir)");
  }
  int64_t until;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    until = lane.applied;
  }
  storage::Repository& repository = *lane.repository;
  if (status.ok()) {
    status = repository.Begin();
    if (status.ok()) status = repository.DeleteEngines(site_id);
    if (status.ok() && request.parameters) status = repository.SetSiteParameters(site_id, *request.parameters);
    if (status.ok()) status = repository.Commit();
    else repository.Rollback();
  }
  if (status.ok()) status = LoadSite(lane, true);
  int64_t after = 0;
  lane.rebuilding_now = true;
  while (status.ok()) {
    auto items = lane.feed->After(after, options_.read_batch);
    if (!items.ok()) {
      status = items.status();
      break;
    }
    bool more = false;
    for (const auto& item : *items) {
      if (item.commit_id > until) break;
      if (cancel_rebuilds_) {
        status = Status::Error("cancelled: the server is stopping");
        break;
      }
      more = true;
      after = item.commit_id;
      // As Apply, without moving the lane's own position.
      (void)ApplyToSite(lane, item, false);
      if (progress && until > 0) progress(static_cast<double>(item.commit_id) / static_cast<double>(until));
    }
    if (!status.ok() || !more || static_cast<int64_t>(items->size()) < options_.read_batch) break;
  }
  lane.rebuilding_now = false;
  if (status.ok()) {
    lane.touched = true;
    for (auto& slot : lane.engines) slot.watermark = until;
    status = Store(lane);
  } else if (cancel_rebuilds_) {
    // Half rebuilt: nothing of it is stored. The site's stored engines are
    // gone, so the next start maps it again from its frames.
    lane.engines.clear();
    lane.touched = false;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++lane.rebuilds;
    lane.rebuilding = false;
  }
  if (request.done) request.done(status);
}

void MapFeed::LaneLoop(Lane& lane) {
  if (Status loaded = LoadSite(lane, false); !loaded.ok()) {
    // One site whose stored map or engine state is unusable must not stop
    // the server: it gets no maps (said once), the others go on.
    LogWarn("no_maps", "mapping feed: site \"" + lane.name + "\" (id " + std::to_string(lane.site_id) + "): no maps: " + loaded.message());
    lane.engines.clear();
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    int64_t from = lane.engines.empty() ? 0 : kEverything;
    for (const auto& slot : lane.engines) from = std::min(from, slot.watermark);
    lane.applied = lane.stored = from;
    lane.loaded = true;
    waiters_changed_ = true;
  }
  wake_.notify_all();
  while (true) {
    std::deque<RebuildRequest> rebuilds;
    bool behind, stopping, flush;
    int64_t target, after;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      lane.wake.wait(lock, [&] {
        return lanes_stopping_ || lane.applied < lane.target || !lane.rebuild_requests.empty() || !lane.queries.empty();
      });
      stopping = lanes_stopping_;
      flush = flush_on_stop_;
      target = lane.target;
      after = lane.applied;
      behind = after < target;
      rebuilds.swap(lane.rebuild_requests);
    }
    RunQueries(lane);
    for (const auto& request : rebuilds) DoRebuild(lane, request);
    if (stopping && !flush) return;
    if (behind && lane.engines.empty()) {
      // No engines on this site: nothing to read back.
      std::lock_guard<std::mutex> lock(mutex_);
      lane.applied = std::max(lane.applied, target);
    } else if (behind) {
      auto items = lane.feed->After(after, options_.read_batch);
      if (!items.ok()) {
        LogError("storage_error", "mapping feed: site \"" + lane.name + "\": reading its frames: " + items.message());
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        continue;
      }
      for (const auto& item : *items) {
        const uint64_t errors = ApplyToSite(lane, item, true);
        {
          std::lock_guard<std::mutex> lock(mutex_);
          lane.applied = std::max(lane.applied, item.commit_id);
          lane.engine_errors += errors;
          if (item.end) ++lane.sessions_ended;
          else {
            ++lane.frames_applied;
            lane.last_received_ns = item.received_at_ns;
          }
        }
        if (++lane.since_store >= options_.persist_every) {
          (void)Store(lane);
          lane.since_store = 0;
        }
        RunQueries(lane);  // a query waits for one item at most
      }
      if (static_cast<int64_t>(items->size()) < options_.read_batch) {
        // Every item of the site up to `target` was committed before this
        // read began, so the read saw them all.
        std::lock_guard<std::mutex> lock(mutex_);
        lane.applied = std::max(lane.applied, target);
      }
    }
    bool caught_up;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      caught_up = lane.applied >= lane.target;
    }
    if (caught_up && (behind || lane.touched)) {
      (void)Store(lane);
      lane.since_store = 0;
    }
    if (stopping) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (lane.applied >= lane.target && lane.rebuild_requests.empty() && lane.queries.empty()) return;
    }
  }
}

void MapFeed::AnswerWaiters() {
  std::vector<std::function<void()>> ready;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const int64_t everywhere = Everywhere(&Lane::stored);
    auto it = std::stable_partition(waiters_.begin(), waiters_.end(), [&](const Waiter& w) {
      return !(w.site_id == 0 ? everywhere >= w.commit_id : StoredOn(w.site_id, w.commit_id));
    });
    for (auto r = it; r != waiters_.end(); ++r) ready.push_back(std::move(r->done));
    waiters_.erase(it, waiters_.end());
  }
  for (auto& done : ready) done();
}

void MapFeed::Loop() {
  while (true) {
    int64_t committed, discovered;
    bool stopping, flush;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] { return stopping_ || committed_ > discovered_ || waiters_changed_; });
      waiters_changed_ = false;
      committed = committed_;
      discovered = discovered_;
      stopping = stopping_;
      flush = flush_on_stop_;
    }
    if (stopping && !flush) return;
    if (committed > discovered) {
      if (!options_.factory) {
        std::lock_guard<std::mutex> lock(mutex_);
        discovered_ = committed;
      } else if (auto sites = repository_.SitesWithItemsAfter(discovered); sites.ok()) {
        const int64_t now = NowNs();
        std::lock_guard<std::mutex> lock(mutex_);
        for (const auto& [site_id, last] : *sites) {
          Lane& lane = LaneFor(site_id);
          if (last <= lane.target) continue;
          if (lane.applied >= lane.target) lane.behind_since_ns = now;
          lane.target = last;
          lane.wake.notify_one();
        }
        // Items committed after `committed` may have been seen too; they
        // are found again next time, which is harmless.
        discovered_ = committed;
      } else {
        LogError("storage_error", "mapping feed: finding new frames: " + sites.message());
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    }
    AnswerWaiters();
    if (stopping) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (committed_ <= discovered_) return;
    }
  }
}

}  // namespace sonomap::ingest
