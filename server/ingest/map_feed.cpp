#include "server/ingest/map_feed.h"

#include "common/log.h"

#include <time.h>

#include <algorithm>
#include <cstdio>
#include <limits>

#include "proto/sonomap/v1/agent.pb.h"
#include "sensor/proto_conversions.h"
#include "server/mapping/map_source_json.h"

namespace sonomap::ingest {
namespace {
double ThreadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}
}  // namespace

Result<std::unique_ptr<MapFeed>> MapFeed::Start(std::unique_ptr<storage::Database> db, MapFeedOptions options) {
  std::unique_ptr<MapFeed> feed(new MapFeed(std::move(db), std::move(options)));
  auto last = feed->repository_.LastCommitId();
  if (!last.ok()) return last.status();
  // Where to start: the lowest stored watermark of any engine (every site's
  // engines are loaded now, so none is missed); with no engines, nothing to do.
  int64_t start = *last;
  if (feed->options_.factory) {
    auto sites = feed->repository_.SitesById();
    if (!sites.ok()) return sites.status();
    for (const auto& s : *sites) {
      // One site whose stored map or engine state is unusable must not stop
      // the server: it gets no maps (said once), the others go on.
      if (Status loaded = feed->LoadSite(s.id, false); !loaded.ok()) {
        LogWarn("no_maps", "mapping feed: site \"" + s.name + "\": no maps: " + loaded.message());
        feed->sites_[s.id] = Site{};
        continue;
      }
      for (int64_t w : feed->sites_[s.id].watermarks) start = std::min(start, w);
    }
  }
  feed->stats_.committed = *last;
  feed->stats_.applied = feed->stats_.stored = start;
  feed->thread_ = std::thread([f = feed.get()] { f->Loop(); });
  return feed;
}

MapFeed::MapFeed(std::unique_ptr<storage::Database> db, MapFeedOptions options)
    : db_(std::move(db)), repository_(*db_), options_(std::move(options)) {}

MapFeed::~MapFeed() { Stop(true); }

void MapFeed::Notify(int64_t commit_id) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.committed = std::max(stats_.committed, commit_id);
  }
  wake_.notify_one();
}

void MapFeed::WhenApplied(int64_t commit_id, std::function<void()> done) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.committed = std::max(stats_.committed, commit_id);
    waiters_.emplace_back(commit_id, std::move(done));
  }
  wake_.notify_one();
}

void MapFeed::Rebuild(int64_t site_id, std::function<void(const Status&)> done) {
  Rebuild(RebuildRequest{site_id, std::nullopt, nullptr, std::move(done)});
}

void MapFeed::Rebuild(RebuildRequest request) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    rebuilds_.push_back(std::move(request));
  }
  wake_.notify_one();
}

void MapFeed::SetItemListener(ItemListener listener) {
  std::lock_guard<std::mutex> lock(mutex_);
  item_listener_ = std::move(listener);
}

void MapFeed::Stop(bool flush) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_ && !thread_.joinable()) return;
    stopping_ = true;
    flush_on_stop_ = flush;
  }
  wake_.notify_one();
  if (thread_.joinable()) thread_.join();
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
    queries_.push_back({site_id, engine, std::move(fn), std::move(done)});
  }
  wake_.notify_one();
  if (ready.wait_for(timeout) != std::future_status::ready) return false;
  try {
    ready.get();  // a promise dropped unset (the feed ended) throws
    return true;
  } catch (const std::future_error&) {
    return false;
  }
}

void MapFeed::RunQueries() {
  std::deque<PendingQuery> queries;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queries.swap(queries_);
  }
  for (auto& q : queries) {
    const mapping::MappingEngine* engine = nullptr;
    if (auto site = SiteFor(q.site_id); site.ok())
      for (const auto& e : (*site)->engines)
        if (e->name() == q.engine) engine = e.get();
    try {
      q.fn(engine);
    } catch (const std::exception& ex) {
      LogError("query_failed", std::string("mapping feed: a query failed: ") + ex.what());
    }
    q.done->set_value();
  }
}

MapFeedStats MapFeed::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

Status MapFeed::LoadSite(int64_t site_id, bool fresh) {
  auto grid = repository_.SiteGrid(site_id);
  if (!grid.ok()) return grid.status();
  std::string name;
  if (auto sites = repository_.SitesById(); sites.ok())
    for (const auto& s : *sites)
      if (s.id == site_id) name = s.name;
  auto parameters = repository_.SiteParameters(site_id);
  if (!parameters.ok()) return parameters.status();
  Site site;
  site.context = {site_id, name, std::move(grid).value(), *parameters};
  site.engines = options_.factory ? options_.factory(site.context) : std::vector<std::unique_ptr<mapping::MappingEngine>>{};
  site.dirty.resize(site.engines.size());
  site.session_seen.resize(site.engines.size());
  site.seen_written.resize(site.engines.size());
  site.watermarks.assign(site.engines.size(), 0);
  for (size_t e = 0; e < site.engines.size() && !fresh; ++e) {
    auto& engine = *site.engines[e];
    auto record = repository_.LoadEngine(site_id, engine.name());
    if (!record.ok()) return record.status();
    if (!*record) continue;
    SONOMAP_RETURN_IF_ERROR(engine.LoadState((*record)->state).WithContext("engine " + engine.name()));
    for (const auto& [key, bytes] : (*record)->cells)
      SONOMAP_RETURN_IF_ERROR(engine.LoadCell(mapping::CellKey::Unpack(key), bytes).WithContext("engine " + engine.name()));
    site.watermarks[e] = (*record)->watermark;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& engine : site.engines)
      published_[{site_id, engine->name()}] = {engine->MapSources(), engine->Note()};
  }
  sites_[site_id] = std::move(site);
  return OkStatus();
}

Result<MapFeed::Site*> MapFeed::SiteFor(int64_t site_id) {
  auto it = sites_.find(site_id);
  if (it == sites_.end()) {
    SONOMAP_RETURN_IF_ERROR(LoadSite(site_id, false));
    it = sites_.find(site_id);
  }
  return &it->second;
}

mapping::FrameOrigin MapFeed::OriginOf(const storage::FeedItem& item) {
  auto it = shapes_.find(item.session_id);
  if (it == shapes_.end()) {
    // The Hello was validated when the session opened; one that no longer
    // reads (a newer rule) leaves the engines without heights, not without frames.
    std::shared_ptr<const sensor::SessionShape> shape;
    v1::Hello hello;
    if (auto bytes = repository_.SessionHello(item.session_id); bytes.ok() && hello.ParseFromString(*bytes))
      if (auto parsed = sensor::ValidateHello(hello); parsed.ok())
        shape = std::make_shared<const sensor::SessionShape>(std::move(parsed).value());
    it = shapes_.emplace(item.session_id, std::move(shape)).first;
  }
  return {item.session_id, item.robot, it->second};
}

uint64_t MapFeed::ApplyToSite(Site& site, const storage::FeedItem& item, bool skip_applied) {
  uint64_t errors = 0;
  bool frame_decoded = false;
  sensor::Frame frame;
  if (!item.end) {
    v1::Frame proto;
    frame_decoded = proto.ParseFromString(item.payload);
    if (frame_decoded) frame = sensor::FromProto(proto);
    else ++errors;
  }
  ItemListener listener;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    listener = item_listener_;
  }
  AppliedItem applied;
  site.touched = true;
  const mapping::FrameOrigin origin = OriginOf(item);
  const double cpu_start = ThreadCpuSeconds();
  for (size_t e = 0; e < site.engines.size(); ++e) {
    if (skip_applied && item.commit_id <= site.watermarks[e]) continue;  // applied before the restart
    auto& engine = *site.engines[e];
    mapping::ChangeSet changed;
    Status status;
    try {
      if (item.end) status = engine.EndSession(item.session_id, changed);
      else if (frame_decoded) status = engine.AddFrame(origin, frame, changed);
    } catch (const std::exception& ex) {
      status = Status::Error(std::string("exception: ") + ex.what());
    }
    if (!status.ok()) ++errors;
    site.watermarks[e] = item.commit_id;
    site.dirty[e].Merge(changed);
    if (item.end) {
      // What the session heard, kept at its end.
      site.snapshots.push_back({e, item.session_id, item.commit_id, mapping::SourcesToJson(engine.SessionSources(item.session_id))});
    } else if (frame_decoded) {
      mapping::ChangeSet seen;
      engine.SeenCells(origin, frame, seen);
      // In blocks, each written once per session (seen_written).
      const int block = mapping::SeenBlockCells(site.context.prior_map.resolution());
      auto& written = site.seen_written[e][item.session_id];
      auto& pending = site.session_seen[e][item.session_id];
      for (const auto& key : seen.keys()) {
        const mapping::CellKey b = mapping::SeenBlock(key, block);
        if (!written.count(b.Pack())) pending.Touch(b);
      }
    }
    if (listener && !changed.empty()) applied.changed_engines.push_back(engine.name());
  }
  if (listener) {
    applied.site_id = item.site_id;
    applied.session_id = item.session_id;
    applied.commit_id = item.commit_id;
    applied.robot = item.robot;
    applied.end = item.end;
    applied.rebuild = rebuilding_;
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
    shapes_.erase(item.session_id);
    for (auto& written : site.seen_written) written.erase(item.session_id);
  }
  const double cpu = ThreadCpuSeconds() - cpu_start;
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.engine_cpu_s += cpu;
  return errors;
}

void MapFeed::Apply(const storage::FeedItem& item) {
  auto site = SiteFor(item.site_id);
  const uint64_t errors = site.ok() ? ApplyToSite(**site, item, true) : 1;
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.applied = item.commit_id;
  stats_.engine_errors += errors;
  (item.end ? stats_.sessions_ended : stats_.frames_applied)++;
}

Status MapFeed::Store() {
  int64_t applied;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    applied = stats_.applied;
  }
  bool any = false;
  for (const auto& [id, site] : sites_) any = any || site.touched;
  if (any) {
    SONOMAP_RETURN_IF_ERROR(repository_.Begin());
    for (auto& [id, site] : sites_) {
      if (!site.touched) continue;
      for (size_t e = 0; e < site.engines.size(); ++e) {
        const auto& engine = *site.engines[e];
        std::vector<std::pair<int64_t, std::string>> cells;
        cells.reserve(site.dirty[e].size());
        for (const auto& key : site.dirty[e].keys()) cells.emplace_back(key.Pack(), engine.CellBytes(key));
        Status saved = repository_.SaveEngine(id, engine.name(), site.watermarks[e], engine.StateBytes(), cells);
        for (const auto& [session, keys] : site.session_seen[e]) {
          if (!saved.ok()) break;
          std::vector<int64_t> packed;
          packed.reserve(keys.size());
          for (const auto& key : keys.keys()) packed.push_back(key.Pack());
          saved = repository_.AddSeenCells(id, engine.name(), session, packed);
          if (const auto w = site.seen_written[e].find(session); saved.ok() && w != site.seen_written[e].end())
            w->second.insert(packed.begin(), packed.end());
        }
        for (const auto& snapshot : site.snapshots)
          if (saved.ok() && snapshot.engine == e)
            saved = repository_.SaveSessionSources(id, engine.name(), snapshot.session_id, snapshot.commit_id, snapshot.sources_json);
        if (!saved.ok()) {
          repository_.Rollback();
          return saved;
        }
      }
    }
    SONOMAP_RETURN_IF_ERROR(repository_.Commit());
    // What is durable is what REST shows: the sources of every touched engine.
    std::vector<std::pair<std::pair<int64_t, std::string>, mapping::MapSnapshot>> fresh;
    for (auto& [id, site] : sites_) {
      if (!site.touched) continue;
      site.touched = false;
      for (auto& d : site.dirty) d.Clear();
      for (auto& d : site.session_seen) d.clear();
      site.snapshots.clear();
      for (const auto& engine : site.engines)
        fresh.push_back({{id, engine->name()}, {engine->MapSources(), engine->Note()}});
    }
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto& [key, sources] : fresh) published_[key] = std::move(sources);
  }
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.stored = applied;
  ++stats_.stores;
  return OkStatus();
}

void MapFeed::DoRebuild(const RebuildRequest& request) {
  const int64_t site_id = request.site_id;
  const auto& progress = request.progress;
  // Everything applied so far is stored first, so the rebuild starts from a
  // consistent database; then the site's engines start empty and replay the
  // site's items up to where the feed is.
  Status status = Store();
  int64_t until;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    until = stats_.applied;
  }
  if (status.ok()) {
    status = repository_.Begin();
    if (status.ok()) status = repository_.DeleteEngines(site_id);
    if (status.ok() && request.parameters) status = repository_.SetSiteParameters(site_id, *request.parameters);
    if (status.ok()) status = repository_.Commit();
    else repository_.Rollback();
  }
  if (status.ok()) status = LoadSite(site_id, true);
  int64_t after = 0;
  rebuilding_ = true;
  while (status.ok()) {
    auto items = repository_.FeedAfter(after, options_.read_batch, site_id);
    if (!items.ok()) {
      status = items.status();
      break;
    }
    bool more = false;
    Site& site = sites_[site_id];
    for (const auto& item : *items) {
      if (item.commit_id > until) break;
      more = true;
      after = item.commit_id;
      // As Apply, without moving the feed's own position.
      (void)ApplyToSite(site, item, false);
      if (progress && until > 0) progress(static_cast<double>(item.commit_id) / static_cast<double>(until));
    }
    if (!more || static_cast<int64_t>(items->size()) < options_.read_batch) break;
  }
  rebuilding_ = false;
  if (status.ok()) {
    Site& site = sites_[site_id];
    site.touched = true;
    for (auto& w : site.watermarks) w = until;
    status = Store();
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.rebuilds;
  }
  if (request.done) request.done(status);
}

void MapFeed::Loop() {
  int64_t since_store = 0;
  while (true) {
    std::vector<RebuildRequest> rebuilds;
    bool behind, stopping, flush;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] {
        return stopping_ || stats_.committed > stats_.applied || !rebuilds_.empty() || !queries_.empty() ||
               (!waiters_.empty() && stats_.stored < stats_.committed) ||
               std::any_of(waiters_.begin(), waiters_.end(), [&](const auto& w) { return w.first <= stats_.stored; });
      });
      behind = stats_.committed > stats_.applied;
      stopping = stopping_;
      flush = flush_on_stop_;
      rebuilds.assign(std::make_move_iterator(rebuilds_.begin()), std::make_move_iterator(rebuilds_.end()));
      rebuilds_.clear();
    }
    if (stopping && !flush) {
      RunQueries();
      return;
    }
    RunQueries();
    for (const auto& request : rebuilds) DoRebuild(request);
    bool caught_up = true;
    if (behind && !options_.factory) {
      // No engines: nothing to read back; the feed only orders the waiters.
      std::lock_guard<std::mutex> lock(mutex_);
      stats_.applied = stats_.committed;
    } else if (behind) {
      int64_t after;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        after = stats_.applied;
      }
      auto items = repository_.FeedAfter(after, options_.read_batch);
      if (items.ok()) {
        for (const auto& item : *items) {
          Apply(item);
          if (++since_store >= options_.persist_every) {
            (void)Store();
            since_store = 0;
          }
        }
        caught_up = static_cast<int64_t>(items->size()) < options_.read_batch;
        if (items->empty()) {
          // The writer reported ids that are not readable (a failed
          // transaction): nothing to wait for beyond what is stored.
          std::lock_guard<std::mutex> lock(mutex_);
          stats_.committed = stats_.applied;
        }
      }
    }
    if (caught_up) {
      (void)Store();
      since_store = 0;
    }
    // Answer the waiters whose commit is stored.
    std::vector<std::function<void()>> ready;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto it = std::stable_partition(waiters_.begin(), waiters_.end(),
                                      [&](const auto& w) { return w.first > stats_.stored; });
      for (auto r = it; r != waiters_.end(); ++r) ready.push_back(std::move(r->second));
      waiters_.erase(it, waiters_.end());
    }
    for (auto& done : ready) done();
    if (stopping) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stats_.committed <= stats_.applied && rebuilds_.empty() && queries_.empty()) return;
    }
  }
}

}  // namespace sonomap::ingest
