#pragma once
// The publisher behind /ws/viewer (proto/sonomap/v1/viewer.proto). Viewers
// subscribe to one (site, engine, layer); the hub answers with a snapshot
// and then, on its own thread every `flush_interval`, sends what changed:
// the layer's changed cells, the engine's sources when they changed, the
// site's robots when one moved, and session starts and ends.
//
// It learns what changed from the mapping feed (MapFeed::AppliedItem, on
// the feed's thread: recorded and left at once) and reads the engines
// through MapFeed::Query between the feed's items, so it never runs on an
// I/O thread nor slows ingest. A layer is read once per flush for all the
// viewers of it and diffed against what they were last sent: the deltas
// are the cells whose value changed, whatever the engine's reason (the ray
// tracer's calibrated α moves every cell a little when it moves). Reading a
// layer costs the grid's size once per flush and per subscribed layer, not
// per frame nor per viewer.
//
// What a viewer is sent goes through ViewerSink, which coalesces (latest
// state wins) and bounds its own queue (viewer_session.h).

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "common/pose2.h"
#include "server/ingest/map_feed.h"
#include "server/storage/database.h"

namespace sonomap::live {

// The changed cells of one layer, shared by every viewer of it.
struct LayerPatch {
  std::string engine, layer;
  uint64_t version = 0;
  std::vector<uint32_t> indices;  // ascending
  std::vector<float> values;      // NaN: nothing there now
  double newest_received_unix_ms = 0;
};

// Where the hub sends a viewer's messages; every call from the hub's thread.
class ViewerSink {
 public:
  virtual ~ViewerSink() = default;
  // In order, never dropped: snapshots, session events, status. A snapshot
  // replaces whatever deltas and latest states are still pending; the
  // tiles of its layer (LayerDelta messages, ViewerHubOptions::snapshot_tile_cells)
  // follow it. A snapshot and its tiles are bounded by --max-map-cells, not
  // by the viewer's queue, which is for what falls behind.
  enum class Event { kOther, kSnapshot, kSnapshotTile };
  virtual void SendEvent(std::shared_ptr<const std::string> message, Event kind) = 0;
  // Coalesced with the patches still pending (later values win).
  virtual void SendPatch(std::shared_ptr<const LayerPatch> patch) = 0;
  // Latest wins: a newer message of the same kind replaces a pending one.
  enum class Latest { kSources, kRobots };
  virtual void SendLatest(Latest kind, std::shared_ptr<const std::string> message) = 0;
};

struct ViewerHubOptions {
  std::chrono::milliseconds flush_interval{100};  // deltas at most this often (issue: 100-200 ms)
  std::chrono::milliseconds query_timeout{5000};  // for the feed to reach a query
  size_t trajectory_points = 2000;                // kept per robot (thinned to every 5 cm)
  std::vector<std::string> engines;               // what may be watched; empty: mapping::EngineNames()
  std::string default_engine = "intensity";       // a Subscribe with engine ""
  // The layer cells a snapshot carries itself; the rest follow it in tiles
  // of as many (about 0.5 MB each), so that no one message grows with the site.
  size_t snapshot_tile_cells = 65536;
};

struct ViewerHubStats {
  uint64_t subscribes = 0, snapshots = 0, patches = 0, cells_sent = 0, flushes = 0, query_timeouts = 0;
  size_t viewers = 0;
};

class ViewerHub {
 public:
  // `db`: the hub's own connection (site names and prior maps).
  ViewerHub(std::unique_ptr<storage::Database> db, ingest::MapFeed& feed, ViewerHubOptions options = {});
  ~ViewerHub();  // Stop()
  ViewerHub(const ViewerHub&) = delete;
  ViewerHub& operator=(const ViewerHub&) = delete;

  // From any thread. engine "" is the default engine, layer "" the engine's first.
  // Answered on the hub's thread: a snapshot, or a ServerStatus saying why not.
  void Subscribe(const std::shared_ptr<ViewerSink>& viewer, std::string site, std::string engine, std::string layer);
  void Unsubscribe(const ViewerSink* viewer);
  // MapFeed::SetItemListener's callback (the feed's thread).
  void OnItem(const ingest::MapFeed::AppliedItem& item);

  void Stop();
  ViewerHubStats stats() const;

 private:
  struct Request {
    std::weak_ptr<ViewerSink> viewer;
    const ViewerSink* raw = nullptr;
    std::string site, engine, layer;
    bool unsubscribe = false;
    bool retry = false;  // again, for a viewer waiting for its site or map
  };
  struct Viewer {
    std::weak_ptr<ViewerSink> sink;
    int64_t site_id = 0;
    std::string engine, layer;
  };
  struct LayerState {  // one (site, engine, layer) with viewers
    std::vector<float> last;  // what its viewers were last sent
    uint64_t version = 0;
    std::string sources;      // the last SourceList sent (serialized)
    std::string unit, description;  // the layer's, for snapshots
    bool dirty = false;
    int64_t newest_received_ns = 0;
  };
  struct Robot {
    std::string name;
    int64_t session_id = 0;
    Pose2 pose;
    double time_unix_s = 0;
    uint64_t seq = 0;
    bool live = true;
    std::deque<Pose2> trajectory;
  };
  struct Site {
    std::map<std::string, Robot> robots;  // by robot name
    bool robots_changed = false;
    std::map<std::string, int64_t> newest_received_ns;  // per engine, since the last flush
    std::map<std::string, bool> dirty;                  // per engine
  };
  using LayerKey = std::tuple<int64_t, std::string, std::string>;

  void Loop();
  // False when the feed did not answer in time: the viewer then waits, told
  // once, and is subscribed on a later retry. `feed_known_busy`: an earlier
  // request of this round found it so; this one waits without asking it.
  bool HandleRequest(const Request& request, bool feed_known_busy = false);
  void Forget(const ViewerSink* viewer);  // whatever it watched, it watches no longer
  void ApplyItems(std::vector<ingest::MapFeed::AppliedItem> items);
  void Flush();
  // The layer (values, unit, description) and sources of `key` as the
  // engine has them now, into `state`'s fields but `last` (into `values`);
  // false when the feed did not answer or there is no such layer (message in `why`).
  // kBusy: the feed did not answer in time; kMissing: `why` says what is missing.
  enum class LayerRead { kRead, kBusy, kMissing };
  LayerRead ReadLayer(const LayerKey& key, std::vector<float>& values, LayerState& state, std::string& why);
  std::string RobotsMessage(const Site& site, bool with_trajectories) const;
  void SendStatus(const std::shared_ptr<ViewerSink>& viewer, int level, const std::string& message, bool refused = false);

  std::unique_ptr<storage::Database> db_;
  ingest::MapFeed& feed_;
  const ViewerHubOptions options_;
  const std::vector<std::string> engine_names_;

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<Request> requests_;
  std::vector<ingest::MapFeed::AppliedItem> items_;
  ViewerHubStats stats_;
  bool stopping_ = false;

  // The hub thread's own.
  std::map<const ViewerSink*, Viewer> viewers_;
  std::map<LayerKey, LayerState> layers_;
  std::map<int64_t, Site> sites_;
  // Viewers whose site or engine map did not exist yet when they
  // subscribed: tried again (at most once a second, while frames are
  // mapped) until it does, so they see it without subscribing again.
  std::map<const ViewerSink*, Request> waiting_;
  std::chrono::steady_clock::time_point next_retry_{};
  // A viewer waits because the feed was busy: retried each second even with
  // no new items (a rebuild maps none), until the feed answers.
  bool feed_was_busy_ = false;
  std::thread thread_;
};

}  // namespace sonomap::live
