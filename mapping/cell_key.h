#pragma once
// Cells of a site's maps addressed by integer keys (OctoMap style): the cell
// (x, y) of the site's prior grid, extended without bound so that a map may
// reach past the prior map's edges. Sparse storage and change sets use them.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

namespace sonomap::mapping {

struct CellKey {
  int32_t x = 0, y = 0;
  bool operator==(const CellKey&) const = default;
  // One 64-bit integer (the storage key); Unpack inverts it.
  int64_t Pack() const {
    return static_cast<int64_t>((static_cast<uint64_t>(static_cast<uint32_t>(x)) << 32) | static_cast<uint32_t>(y));
  }
  static CellKey Unpack(int64_t packed) {
    const auto u = static_cast<uint64_t>(packed);
    return {static_cast<int32_t>(static_cast<uint32_t>(u >> 32)), static_cast<int32_t>(static_cast<uint32_t>(u))};
  }
};

// Keys in row INT32_MIN are an engine's records, not cells: no map reaches
// 2^31 cells below its origin. The ray engines keep their rays there, in
// blocks (the feed stores them as it stores cells: only the blocks that
// changed).
inline constexpr int32_t kRecordRow = INT32_MIN;
inline constexpr CellKey RecordKey(int32_t index) { return {index, kRecordRow}; }
inline constexpr bool IsRecord(CellKey key) { return key.y == kRecordRow; }

struct CellKeyHash {
  size_t operator()(const CellKey& k) const {
    // splitmix64 of the packed key: neighbouring cells spread over the buckets.
    uint64_t z = static_cast<uint64_t>(k.Pack()) + 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return static_cast<size_t>(z ^ (z >> 31));
  }
};

// The cells an update changed, each once (OctoMap's computeUpdate /
// enableChangeDetection): what storage rewrites and the viewer sends.
class ChangeSet {
 public:
  void Touch(CellKey key) {
    if (seen_.insert(key).second) keys_.push_back(key);
  }
  void Merge(const ChangeSet& other) {
    for (const CellKey& k : other.keys_) Touch(k);
  }
  const std::vector<CellKey>& keys() const { return keys_; }  // in first-touch order
  bool empty() const { return keys_.empty(); }
  size_t size() const { return keys_.size(); }
  void Clear() {
    keys_.clear();
    seen_.clear();
  }

 private:
  std::vector<CellKey> keys_;
  std::unordered_set<CellKey, CellKeyHash> seen_;
};

// What sessions saw is kept in blocks of about 0.25 m (what "did the robot
// look here" needs; a cell's 5 cm would write 25 times the rows): the block
// of a cell, with the block's edge in cells for the site's resolution.
inline int SeenBlockCells(double resolution) { return std::max(1, static_cast<int>(std::lround(0.25 / resolution))); }
inline CellKey SeenBlock(CellKey cell, int block_cells) {
  const auto down = [&](int32_t v) { return static_cast<int32_t>(v >= 0 ? v / block_cells : -((-v - 1) / block_cells) - 1); };
  return {down(cell.x), down(cell.y)};
}

// What the robot observed, by cell: the least level a source there would
// have needed for the robot to hear it (dB SPL re 1 m, towards the robot;
// MappingEngine::SeenCells says how). A place observed several times keeps
// its least level, the most sensitive look. kHeardAnything: a look that
// cannot tell a level (a frame without a calibrated scan, or a row stored
// before levels were): any source there would count as heard.
inline constexpr float kHeardAnything = -std::numeric_limits<float>::infinity();

// levels[key] becomes the lesser of what it held and `least_level_db`.
template <typename LevelMap, typename Key>
void KeepLeast(LevelMap& levels, const Key& key, float least_level_db) {
  const auto [it, added] = levels.try_emplace(key, least_level_db);
  if (!added && least_level_db < it->second) it->second = least_level_db;
}

// A frame observes thousands of places, many twice; the feed asks every
// frame. So the cells are kept flat (each once, in the order first
// observed) and found through an open-addressing index, both reused from
// frame to frame after Clear(): after the first frames nothing is
// allocated (a node-based map allocated and freed a node per cell, a tenth
// of the server's time at 200 robots).
class SeenLevels {
 public:
  void Observe(CellKey key, float least_level_db) {
    if (2 * (levels_.size() + 1) > index_.size()) Grow();
    const size_t mask = index_.size() - 1;
    for (size_t slot = CellKeyHash{}(key) & mask;; slot = (slot + 1) & mask) {
      const int32_t at = index_[slot];
      if (at < 0) {
        index_[slot] = static_cast<int32_t>(levels_.size());
        levels_.emplace_back(key, least_level_db);
        return;
      }
      auto& [k, level] = levels_[static_cast<size_t>(at)];
      if (k == key) {
        if (least_level_db < level) level = least_level_db;
        return;
      }
    }
  }
  // Each cell observed, once, with its least level.
  const std::vector<std::pair<CellKey, float>>& levels() const { return levels_; }
  bool empty() const { return levels_.empty(); }
  // Forgets every cell, keeping the storage (an engine that observes
  // nothing leaves the index as it was: no sweep of it).
  void Clear() {
    if (levels_.empty()) return;
    levels_.clear();
    std::fill(index_.begin(), index_.end(), -1);
  }

 private:
  void Grow() {
    index_.assign(std::max<size_t>(1024, 2 * index_.size()), -1);
    const size_t mask = index_.size() - 1;
    for (size_t i = 0; i < levels_.size(); ++i) {
      size_t slot = CellKeyHash{}(levels_[i].first) & mask;
      while (index_[slot] >= 0) slot = (slot + 1) & mask;
      index_[slot] = static_cast<int32_t>(i);
    }
  }
  std::vector<std::pair<CellKey, float>> levels_;
  std::vector<int32_t> index_;  // a power of two, at most half full: levels_'s index, or -1
};

// A session's seen blocks: packed SeenBlock key -> its least level (above),
// kept with KeepLeast.
using SeenBlocks = std::map<int64_t, float>;

// How far a block's least level must fall below what was stored for it
// before it is stored again (dB). A session looks at a place again and
// again, and its least level creeps down with every look: the scans'
// scatter (an SRP scan's own, about 0.2 dB) draws a new least now and
// then, and a robot closing in on a place lowers it by 20 log10 of the
// distance's ratio. Writing every fall wrote twice the rows (the ingest
// bench's 80 robots: 200 rows a session a store, 110 with the step), the
// seen rows being a sixth of the server's time. Half the scatter, a tenth
// of the change detector's place_db (source_changes.h): a stored level
// overstates the session's least by less than that, which no comparison
// of places can tell from a scan's noise.
inline constexpr float kSeenLevelStepDb = 0.1f;

// One frame's seen blocks (SeenLevels by SeenBlock) into what a session
// has yet to store: each block new to `written` (what was stored for the
// session, packed key -> level), or whose level fell by more than
// kSeenLevelStepDb below it, keeps its least level in `pending`.
template <typename WrittenMap>
void KeepFallen(const SeenLevels& frame_blocks, const WrittenMap& written, SeenBlocks& pending) {
  for (const auto& [key, level] : frame_blocks.levels()) {
    const int64_t b = key.Pack();
    if (const auto w = written.find(b); w == written.end() || level < w->second - kSeenLevelStepDb) KeepLeast(pending, b, level);
  }
}

}  // namespace sonomap::mapping
