#include "server/live/viewer_hub.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>

#include "mapping/colour_policy.h"
#include "mapping/engines.h"
#include "server/storage/repository.h"
#include "sonomap/v1/viewer.pb.h"

namespace sonomap::live {

namespace {

// What a viewer is told when the feed has not reached its query in time
// (a rebuild, or a backlog on a loaded machine); it waits and is retried.
constexpr char kFeedBusy[] = "the mapping feed is busy (a rebuild, or behind); you are subscribed once it answers";

void ToProto(const mapping::MapSource& s, v1::ViewerSource& out) {
  out.set_x(s.x);
  out.set_y(s.y);
  if (s.level_db) out.set_level_db(*s.level_db);
  if (s.direction) out.set_direction_rad(*s.direction);
  for (const auto& sector : s.sectors) {
    auto* p = out.add_sectors();
    p->set_from_rad(sector.from);
    p->set_to_rad(sector.to);
    p->set_level_db(sector.level_db);
    p->set_count(sector.count);
  }
  out.set_confidence(s.confidence);
  if (s.probability) out.set_probability(*s.probability);
  if (s.cluster_size) out.set_cluster_size(*s.cluster_size);
  if (s.on_wall) out.set_on_wall(*s.on_wall);
}

std::shared_ptr<const std::string> Serialized(const v1::ViewerMessage& m) {
  return std::make_shared<const std::string>(m.SerializeAsString());
}

// Equal as stored: NaN equals NaN, so an empty cell is not "changed" every flush.
bool SameBits(float a, float b) { return std::bit_cast<uint32_t>(a) == std::bit_cast<uint32_t>(b); }

}  // namespace

ViewerHub::ViewerHub(std::unique_ptr<storage::Database> db, ingest::MapFeed& feed, ViewerHubOptions options)
    : db_(std::move(db)),
      feed_(feed),
      options_(std::move(options)),
      engine_names_(options_.engines.empty() ? mapping::EngineNames() : options_.engines) {
  thread_ = std::thread([this] { Loop(); });
}

ViewerHub::~ViewerHub() { Stop(); }

void ViewerHub::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_one();
  if (thread_.joinable()) thread_.join();
}

ViewerHubStats ViewerHub::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

void ViewerHub::Subscribe(const std::shared_ptr<ViewerSink>& viewer, std::string site, std::string engine,
                          std::string layer) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    requests_.push_back({viewer, viewer.get(), std::move(site), std::move(engine), std::move(layer), false});
    ++stats_.subscribes;
  }
  wake_.notify_one();
}

void ViewerHub::Unsubscribe(const ViewerSink* viewer) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    requests_.push_back({{}, viewer, "", "", "", true});
  }
  wake_.notify_one();
}

void ViewerHub::OnItem(const ingest::MapFeed::AppliedItem& item) {
  std::lock_guard<std::mutex> lock(mutex_);
  items_.push_back(item);
}

void ViewerHub::Loop() {
  auto next_flush = std::chrono::steady_clock::now() + options_.flush_interval;
  for (;;) {
    std::deque<Request> requests;
    std::vector<ingest::MapFeed::AppliedItem> items;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait_until(lock, next_flush, [&] { return stopping_ || !requests_.empty(); });
      if (stopping_) return;
      requests.swap(requests_);
      items.swap(items_);
    }
    const bool mapped = !items.empty();
    ApplyItems(std::move(items));
    // Once the feed is found busy, the other new viewers wait for the retry
    // instead of each waiting query_timeout here while deltas stand still.
    bool feed_answers = true;
    for (const auto& r : requests) feed_answers = HandleRequest(r, !feed_answers) && feed_answers;
    if (!feed_answers) feed_was_busy_ = true;
    if ((mapped || feed_was_busy_) && !waiting_.empty() && std::chrono::steady_clock::now() >= next_retry_) {
      next_retry_ = std::chrono::steady_clock::now() + std::chrono::seconds(1);
      std::vector<Request> again;
      for (auto it = waiting_.begin(); it != waiting_.end();)
        if (it->second.viewer.expired()) {
          it = waiting_.erase(it);
        } else {
          again.push_back(it->second);
          again.back().retry = true;
          ++it;
        }
      feed_was_busy_ = false;
      for (const auto& r : again)
        if (!HandleRequest(r)) {
          feed_was_busy_ = true;
          break;  // the rest wait for the next retry
        }
    }
    if (std::chrono::steady_clock::now() >= next_flush) {
      Flush();
      next_flush = std::chrono::steady_clock::now() + options_.flush_interval;
    }
  }
}

void ViewerHub::SendStatus(const std::shared_ptr<ViewerSink>& viewer, int level, const std::string& message, bool refused) {
  v1::ViewerMessage m;
  m.mutable_status()->set_level(static_cast<v1::ServerStatus::Level>(level));
  m.mutable_status()->set_message(message);
  m.mutable_status()->set_subscription_refused(refused);
  viewer->SendEvent(Serialized(m), ViewerSink::Event::kOther);
}

ViewerHub::LayerRead ViewerHub::ReadLayer(const LayerKey& key, std::vector<float>& values, LayerState& state,
                                          std::string& why) {
  struct Read {
    bool found = false;
    std::string why;
    std::vector<float> values;
    std::string sources, unit, description;
  };
  // The query may still run after a timeout: it owns what it writes.
  auto read = std::make_shared<Read>();
  const auto& [site_id, engine_name, layer] = key;
  const bool answered = feed_.Query(site_id, engine_name, [read, layer = layer](const mapping::MappingEngine* engine) {
    if (!engine) {
      read->why = "no map yet";
      return;
    }
    auto grid = engine->Layer(layer);
    if (!grid.ok()) {
      read->why = grid.message();
      return;
    }
    read->values = std::move(grid->values);
    read->unit = std::move(grid->unit);
    read->description = std::move(grid->description);
    v1::SourceList list;
    list.set_engine(engine->name());
    for (const auto& s : engine->MapSources()) ToProto(s, *list.add_sources());
    read->sources = list.SerializeAsString();
    read->found = true;
  }, options_.query_timeout);
  if (!answered) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.query_timeouts;
    return LayerRead::kBusy;
  }
  if (!read->found) {
    why = read->why;
    return LayerRead::kMissing;
  }
  values = std::move(read->values);
  state.sources = std::move(read->sources);
  state.unit = std::move(read->unit);
  state.description = std::move(read->description);
  return LayerRead::kRead;
}

void ViewerHub::Forget(const ViewerSink* viewer) {
  if (const auto old = viewers_.find(viewer); old != viewers_.end()) {
    const LayerKey key{old->second.site_id, old->second.engine, old->second.layer};
    viewers_.erase(old);
    const bool still_watched = std::any_of(viewers_.begin(), viewers_.end(), [&](const auto& v) {
      return LayerKey{v.second.site_id, v.second.engine, v.second.layer} == key;
    });
    if (!still_watched) layers_.erase(key);
  }
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.viewers = viewers_.size();
}

bool ViewerHub::HandleRequest(const Request& request, bool feed_known_busy) {
  waiting_.erase(request.raw);
  // Refused: the viewer is told why. Not yet there: the viewer is told once,
  // and subscribed when it is. The feed busy: the same, and the caller hears
  // it (false) so as not to wait on the feed again for every other viewer.
  const auto refuse = [&](const std::shared_ptr<ViewerSink>& sink, const std::string& message) {
    SendStatus(sink, v1::ServerStatus::WARNING, message, true);
    return true;
  };
  const auto not_yet = [&](const std::shared_ptr<ViewerSink>& sink, const std::string& message) {
    waiting_[request.raw] = request;
    if (!request.retry) SendStatus(sink, v1::ServerStatus::WARNING, message);
    return true;
  };
  const auto busy = [&](const std::shared_ptr<ViewerSink>& sink) {
    not_yet(sink, kFeedBusy);
    return false;
  };
  Forget(request.raw);
  if (request.unsubscribe) return true;
  const auto sink = request.viewer.lock();
  if (!sink) return true;
  if (feed_known_busy) return busy(sink);

  storage::Repository repository(*db_);
  auto site = repository.FindSite(request.site);
  if (!site.ok()) return refuse(sink, "site \"" + request.site + "\": " + site.message());
  if (!*site) return not_yet(sink, "site \"" + request.site + "\": no such site");
  const int64_t site_id = (*site)->id;
  auto map_bytes = repository.SiteMap(site_id);
  v1::ViewerMessage message;
  auto& snapshot = *message.mutable_snapshot();
  if (!map_bytes.ok() || !snapshot.mutable_prior_map()->ParseFromString(*map_bytes))
    return refuse(sink, "site \"" + request.site + "\": its prior map cannot be read");
  const std::string engine = request.engine.empty() ? options_.default_engine : request.engine;
  const auto& names = engine_names_;
  if (std::find(names.begin(), names.end(), engine) == names.end()) {
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
    return refuse(sink, "engine \"" + engine + "\": expected one of " + list);
  }
  // What each engine offers, and the subscribed engine's note.
  struct Offer {
    std::vector<std::vector<std::string>> layers;
    std::string note;
  };
  auto offer = std::make_shared<Offer>();
  offer->layers.resize(names.size());
  for (size_t i = 0; i < names.size(); ++i) {
    const bool wanted = names[i] == engine;
    if (!feed_.Query(site_id, names[i], [offer, i, wanted](const mapping::MappingEngine* e) {
          if (!e) return;
          offer->layers[i] = e->LayerNames();
          // Why the map shows nothing: no input, or no source found in it.
          if (wanted) offer->note = e->Note().empty() ? e->EmptyReason() : e->Note();
        }, options_.query_timeout)) {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.query_timeouts;
      return busy(sink);
    }
  }
  const auto& layers = offer->layers[std::find(names.begin(), names.end(), engine) - names.begin()];
  if (layers.empty()) return not_yet(sink, "site \"" + request.site + "\": no " + engine + " map yet");
  const std::string layer = request.layer.empty() ? layers.front() : request.layer;
  if (std::find(layers.begin(), layers.end(), layer) == layers.end()) {
    std::string list;
    for (const auto& n : layers) list += (list.empty() ? "" : ", ") + n;
    return refuse(sink, "layer \"" + layer + "\": engine " + engine + " has " + list);
  }

  const LayerKey key{site_id, engine, layer};
  auto state = layers_.find(key);
  if (state == layers_.end()) {
    LayerState fresh;
    std::string why;
    const LayerRead read = ReadLayer(key, fresh.last, fresh, why);
    if (read == LayerRead::kBusy) return busy(sink);
    if (read == LayerRead::kMissing)
      return refuse(sink, engine + " layer " + layer + ": " + why);
    fresh.version = 1;
    state = layers_.emplace(key, std::move(fresh)).first;
  }
  const auto& prior = snapshot.prior_map();
  snapshot.set_site(request.site);
  auto& grid = *snapshot.mutable_layer();
  grid.set_site(request.site);
  grid.set_engine(engine);
  grid.set_layer(layer);
  grid.set_resolution(prior.resolution());
  *grid.mutable_origin() = prior.origin();
  grid.set_width(prior.width());
  grid.set_height(prior.height());
  auto& cells = *snapshot.mutable_layer_cells();
  cells.set_engine(engine);
  cells.set_layer(layer);
  cells.set_layer_version(state->second.version);
  // The first snapshot_tile_cells observed cells in the snapshot, the rest in tiles after it.
  std::vector<v1::ViewerMessage> tiles;
  for (size_t i = 0; i < state->second.last.size(); ++i) {
    if (std::isnan(state->second.last[i])) continue;
    v1::LayerDelta* into = &cells;
    if (static_cast<size_t>(cells.indices_size()) >= options_.snapshot_tile_cells) {
      if (tiles.empty() || static_cast<size_t>(tiles.back().layer_delta().indices_size()) >= options_.snapshot_tile_cells) {
        auto& tile = *tiles.emplace_back().mutable_layer_delta();
        tile.set_engine(engine);
        tile.set_layer(layer);
        tile.set_layer_version(state->second.version);
      }
      into = tiles.back().mutable_layer_delta();
    }
    into->add_indices(static_cast<uint32_t>(i));
    into->add_values(state->second.last[i]);
  }
  grid.set_unit(state->second.unit);
  grid.set_description(state->second.description);
  grid.set_colour_range_db(mapping::LayerColourRangeDb(state->second.unit));
  grid.set_rose_range_db(mapping::kRoseRangeDb);
  for (size_t i = 0; i < names.size(); ++i) {
    auto* e = snapshot.add_engines();
    e->set_engine(names[i]);
    for (const auto& l : offer->layers[i]) e->add_layers(l);
  }
  snapshot.mutable_sources()->ParseFromString(state->second.sources);
  snapshot.mutable_robots()->ParseFromString(RobotsMessage(sites_[site_id], true));
  snapshot.set_layer_version(state->second.version);
  snapshot.set_note(offer->note);
  viewers_[request.raw] = {sink, site_id, engine, layer};
  sink->SendEvent(Serialized(message), ViewerSink::Event::kSnapshot);
  for (const auto& tile : tiles) sink->SendEvent(Serialized(tile), ViewerSink::Event::kSnapshotTile);
  std::lock_guard<std::mutex> lock(mutex_);
  ++stats_.snapshots;
  stats_.viewers = viewers_.size();
  return true;
}

std::string ViewerHub::RobotsMessage(const Site& site, bool with_trajectories) const {
  v1::RobotPoses poses;
  for (const auto& [name, robot] : site.robots) {
    auto* p = poses.add_robots();
    p->set_robot(name);
    p->set_session_id(robot.session_id);
    p->mutable_pose()->set_x(robot.pose.x);
    p->mutable_pose()->set_y(robot.pose.y);
    p->mutable_pose()->set_theta(robot.pose.theta);
    p->set_time_unix_s(robot.time_unix_s);
    p->set_seq(robot.seq);
    p->set_live(robot.live);
    if (with_trajectories)
      for (const auto& q : robot.trajectory) {
        auto* t = p->add_trajectory();
        t->set_x(q.x);
        t->set_y(q.y);
        t->set_theta(q.theta);
      }
  }
  return poses.SerializeAsString();
}

void ViewerHub::ApplyItems(std::vector<ingest::MapFeed::AppliedItem> items) {
  for (auto& item : items) {
    Site& site = sites_[item.site_id];
    for (const auto& engine : item.changed_engines) {
      site.dirty[engine] = true;
      auto& newest = site.newest_received_ns[engine];
      newest = std::max(newest, item.received_at_ns);
    }
    if (item.rebuild) continue;  // old frames again: not where the robots are
    std::optional<v1::ViewerMessage> event;
    if (item.end) {
      for (auto& [name, robot] : site.robots)
        if (robot.session_id == item.session_id && robot.live) {
          robot.live = false;
          site.robots_changed = true;
        }
      event.emplace();
      event->mutable_session()->set_ended(true);
    } else if (item.pose) {
      Robot& robot = site.robots[item.robot];
      if (robot.session_id != item.session_id) {
        robot = Robot{};
        robot.session_id = item.session_id;
        event.emplace();
        event->mutable_session()->set_ended(false);
      }
      robot.name = item.robot;
      robot.pose = *item.pose;
      robot.time_unix_s = item.time_unix_s;
      robot.seq = item.seq;
      robot.live = true;
      // Thinned to a point every 5 cm, the oldest dropped beyond the cap.
      if (robot.trajectory.empty() || std::hypot(robot.trajectory.back().x - item.pose->x,
                                                 robot.trajectory.back().y - item.pose->y) >= 0.05) {
        robot.trajectory.push_back(*item.pose);
        while (robot.trajectory.size() > options_.trajectory_points) robot.trajectory.pop_front();
      }
      site.robots_changed = true;
    }
    if (event) {
      event->mutable_session()->set_session_id(item.session_id);
      event->mutable_session()->set_robot(item.robot);
      const auto message = Serialized(*event);
      for (const auto& [raw, viewer] : viewers_)
        if (viewer.site_id == item.site_id)
          if (auto sink = viewer.sink.lock()) sink->SendEvent(message, ViewerSink::Event::kOther);
    }
  }
}

void ViewerHub::Flush() {
  uint64_t patches = 0, cells = 0;
  // Viewers gone without unsubscribing (their session ended) are dropped here.
  for (auto it = viewers_.begin(); it != viewers_.end();)
    it = it->second.sink.expired() ? viewers_.erase(it) : std::next(it);
  for (auto it = layers_.begin(); it != layers_.end();) {
    const auto& key = it->first;
    std::vector<std::shared_ptr<ViewerSink>> sinks;
    for (const auto& [raw, viewer] : viewers_)
      if (LayerKey{viewer.site_id, viewer.engine, viewer.layer} == key)
        if (auto sink = viewer.sink.lock()) sinks.push_back(std::move(sink));
    if (sinks.empty()) {
      it = layers_.erase(it);
      continue;
    }
    LayerState& state = it->second;
    Site& site = sites_[std::get<0>(key)];
    const std::string& engine = std::get<1>(key);
    if (site.dirty[engine]) {
      std::vector<float> values;
      const std::string previous_sources = state.sources;  // ReadLayer leaves state alone when it fails
      std::string why;
      if (ReadLayer(key, values, state, why) == LayerRead::kRead) {
        auto patch = std::make_shared<LayerPatch>();
        patch->engine = engine;
        patch->layer = std::get<2>(key);
        const bool same_shape = values.size() == state.last.size();
        for (size_t i = 0; i < values.size(); ++i)
          if (!same_shape || !SameBits(values[i], state.last[i])) {
            patch->indices.push_back(static_cast<uint32_t>(i));
            patch->values.push_back(values[i]);
          }
        state.last = std::move(values);
        if (!patch->indices.empty()) {
          patch->version = ++state.version;
          patch->newest_received_unix_ms = static_cast<double>(site.newest_received_ns[engine]) * 1e-6;
          cells += patch->indices.size();
          ++patches;
          const std::shared_ptr<const LayerPatch> shared = std::move(patch);
          for (const auto& sink : sinks) sink->SendPatch(shared);
        }
        if (state.sources != previous_sources) {
          v1::ViewerMessage m;
          m.mutable_sources()->ParseFromString(state.sources);
          const auto message = Serialized(m);
          for (const auto& sink : sinks) sink->SendLatest(ViewerSink::Latest::kSources, message);
        }
      }
    }
    ++it;
  }
  for (auto& [site_id, site] : sites_) {
    for (auto& [engine, dirty] : site.dirty) dirty = false;
    site.newest_received_ns.clear();
    if (!site.robots_changed) continue;
    site.robots_changed = false;
    std::shared_ptr<const std::string> message;
    for (const auto& [raw, viewer] : viewers_) {
      if (viewer.site_id != site_id) continue;
      auto sink = viewer.sink.lock();
      if (!sink) continue;
      if (!message) {
        v1::ViewerMessage m;
        m.mutable_robots()->ParseFromString(RobotsMessage(site, false));
        message = Serialized(m);
      }
      sink->SendLatest(ViewerSink::Latest::kRobots, message);
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  ++stats_.flushes;
  stats_.patches += patches;
  stats_.cells_sent += cells;
  stats_.viewers = viewers_.size();
}

}  // namespace sonomap::live
