#include "tile_index.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <unordered_map>

namespace gpmap::map_internal {

const GaussianProcess& MapModel::PrototypeFor(const TileKey& key) const {
  if (fields.empty()) return *prototype;
  const TileKey tile = key.LevelZero();
  auto it = fields.find({tile.x, tile.y});
  return it == fields.end() ? *prototype : *it->second.prototype;
}

TileIndex::TileIndex(double tile_size, int max_split_depth, SubmapOptions submap_options,
                     std::shared_ptr<const MapModel> model, std::int64_t factor_budget)
    : tile_size_(tile_size),
      max_split_depth_(max_split_depth),
      submap_options_(submap_options),
      factor_budget_(factor_budget),
      model_(std::move(model)) {}

double TileIndex::SideAt(int level) const { return std::ldexp(tile_size_, -level); }

TileKey TileIndex::KeyAt(int level, double x, double y) const {
  const double side = SideAt(level);
  constexpr double kLimit = 1 << 30;
  auto index = [&](double v) {
    return static_cast<int>(std::clamp(std::floor(v / side), -kLimit, kLimit));
  };
  return {level, index(x), index(y)};
}

std::shared_ptr<const MapModel> TileIndex::model() const {
  absl::ReaderMutexLock lock(&mutex_);
  return model_;
}

void TileIndex::Publish(std::shared_ptr<const MapModel> model) {
  absl::MutexLock lock(&mutex_);
  model_ = std::move(model);
}

std::vector<std::shared_ptr<Tile>> TileIndex::Leaves() const {
  absl::ReaderMutexLock lock(&mutex_);
  std::vector<std::shared_ptr<Tile>> leaves;
  leaves.reserve(tiles_.size());
  for (const auto& [key, tile] : tiles_) {
    if (!tile->split) leaves.push_back(tile);
  }
  return leaves;
}

std::vector<std::shared_ptr<Tile>> TileIndex::Cells() const {
  absl::ReaderMutexLock lock(&mutex_);
  std::vector<std::shared_ptr<Tile>> cells;
  cells.reserve(tiles_.size());
  for (const auto& [key, tile] : tiles_) cells.push_back(tile);
  return cells;
}

void TileIndex::Restore(std::vector<std::shared_ptr<Tile>> cells) {
  Clear();
  for (const std::shared_ptr<Tile>& tile : cells) {
    absl::MutexLock tile_lock(&tile->mutex);
    Account(*tile);
  }
  absl::MutexLock lock(&mutex_);
  for (std::shared_ptr<Tile>& tile : cells) tiles_.emplace(tile->key, std::move(tile));
}

void TileIndex::Clear() {
  std::map<TileKey, std::shared_ptr<Tile>> old;
  {
    absl::MutexLock lock(&mutex_);
    old.swap(tiles_);
  }
  for (const auto& [key, tile] : old) {
    absl::MutexLock tile_lock(&tile->mutex);
    Retire(*tile);
  }
}

absl::Status TileIndex::Use(Tile& tile) {
  Touch(tile);
  if (tile.submap.resident()) return absl::OkStatus();
  if (absl::Status status = tile.submap.RestoreFactor(); !status.ok()) return status;
  ++rebuilds_;
  Account(tile);
  return absl::OkStatus();
}

void TileIndex::Touch(const Tile& tile) const {
  tile.last_used.store(clock_.fetch_add(1, std::memory_order_relaxed) + 1,
                       std::memory_order_relaxed);
}

void TileIndex::Account(Tile& tile) {
  if (tile.retired) return;
  const std::int64_t bytes = tile.submap.resident() ? tile.submap.factor_bytes() : 0;
  resident_bytes_ += bytes - tile.counted_bytes;
  resident_factors_ += (bytes > 0 ? 1 : 0) - (tile.counted_bytes > 0 ? 1 : 0);
  tile.counted_bytes = bytes;
}

void TileIndex::Retire(Tile& tile) {
  tile.submap.ReleaseFactor();
  Account(tile);
  tile.retired = true;
}

void TileIndex::EnforceBudget() {
  if (factor_budget_ <= 0 || resident_bytes_.load() <= factor_budget_) return;
  if (!eviction_mutex_.TryLock()) return;
  std::vector<std::pair<std::uint64_t, std::shared_ptr<Tile>>> order;
  for (std::shared_ptr<Tile>& tile : Leaves()) {
    const std::uint64_t used = tile->last_used.load(std::memory_order_relaxed);
    order.emplace_back(used, std::move(tile));
  }
  std::sort(order.begin(), order.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  const std::int64_t target = factor_budget_ - factor_budget_ / 10;
  for (const auto& [used, tile] : order) {
    if (resident_bytes_.load() <= target) break;
    if (!tile->mutex.TryLock()) continue;  // in use: it is not cold
    if (tile->submap.resident() && tile->submap.size() > 0) {
      tile->submap.ReleaseFactor();
      Account(*tile);
      ++evictions_;
    }
    tile->mutex.Unlock();
  }
  eviction_mutex_.Unlock();
}

FactorStatistics TileIndex::factor_statistics() const {
  return {resident_factors_.load(), resident_bytes_.load(), evictions_.load(), rebuilds_.load()};
}

void TileIndex::VisitLocked(const TileKey& key, const Box& box, std::vector<Tile*>* leaves) const {
  auto it = tiles_.find(key);
  if (it == tiles_.end()) return;
  if (!it->second->split) {
    leaves->push_back(it->second.get());
    return;
  }
  const double side = SideAt(key.level + 1);
  for (int c = 0; c < 4; ++c) {
    const TileKey child{key.level + 1, 2 * key.x + c % 2, 2 * key.y + c / 2};
    if (child.x * side <= box.max_x && (child.x + 1) * side >= box.min_x &&
        child.y * side <= box.max_y && (child.y + 1) * side >= box.min_y) {
      VisitLocked(child, box, leaves);
    }
  }
}

void TileIndex::CollectLeavesLocked(const Box& box, std::vector<Tile*>* leaves) const {
  // Depth first from the level-0 tiles that meet the box, into the children that meet it.
  const TileKey low = KeyAt(0, box.min_x, box.min_y), high = KeyAt(0, box.max_x, box.max_y);
  for (int ty = low.y; ty <= high.y; ++ty) {
    for (int tx = low.x; tx <= high.x; ++tx) VisitLocked(TileKey{0, tx, ty}, box, leaves);
  }
}

Tile* TileIndex::FindLeafLocked(double x, double y) const {
  for (int level = 0; level <= max_split_depth_; ++level) {
    auto it = tiles_.find(KeyAt(level, x, y));
    if (it == tiles_.end()) return nullptr;
    if (!it->second->split) return it->second.get();
  }
  return nullptr;
}

std::vector<TileIndex::Batch> TileIndex::GroupByLeaf(const Observations& candidates) {
  std::vector<Batch> batches;
  std::unordered_map<const Tile*, int> index;
  absl::MutexLock lock(&mutex_);
  for (int i = 0; i < candidates.size(); ++i) {
    const double* a = candidates.start(i);
    const double* b = candidates.end(i);
    const double x = 0.5 * (a[0] + b[0]), y = 0.5 * (a[1] + b[1]);
    Tile* leaf = FindLeafLocked(x, y);
    std::shared_ptr<Tile> owner;
    if (leaf == nullptr) {
      const TileKey key = KeyAt(0, x, y);
      owner = std::make_shared<Tile>(key, Submap(model_->PrototypeFor(key), submap_options_));
      tiles_.emplace(key, owner);
      leaf = owner.get();
    }
    auto [entry, inserted] = index.try_emplace(leaf, static_cast<int>(batches.size()));
    if (inserted) {
      if (!owner) owner = tiles_.at(leaf->key);
      batches.emplace_back(std::move(owner), Observations(2));
    }
    batches[entry->second].second.AddFrom(candidates, i);
  }
  return batches;
}

absl::Status TileIndex::SplitLeaf(const std::shared_ptr<Tile>& leaf) {
  // The children are built beside the leaf; the index then points at them.
  const TileKey key = leaf->key;
  const double side = SideAt(key.level + 1);
  std::shared_ptr<const MapModel> current = model();
  std::array<Observations, 4> parts{Observations(2), Observations(2), Observations(2),
                                    Observations(2)};
  {
    absl::ReaderMutexLock lock(&leaf->mutex);
    const Observations& o = leaf->submap.gp().observations();
    for (int i = 0; i < o.size(); ++i) {
      const double x = 0.5 * (o.start(i)[0] + o.end(i)[0]);
      const double y = 0.5 * (o.start(i)[1] + o.end(i)[1]);
      const int cx = std::clamp(static_cast<int>(std::floor(x / side)) - 2 * key.x, 0, 1);
      const int cy = std::clamp(static_cast<int>(std::floor(y / side)) - 2 * key.y, 0, 1);
      parts[cy * 2 + cx].AddFrom(o, i);
    }
  }
  std::array<std::shared_ptr<Tile>, 4> children;
  std::array<absl::Status, 4> statuses;
  tbb::parallel_for(0, 4, [&](int c) {
    const TileKey child{key.level + 1, 2 * key.x + c % 2, 2 * key.y + c / 2};
    Submap submap(current->PrototypeFor(child), submap_options_);
    statuses[c] = submap.Load(parts[c]);
    children[c] = std::make_shared<Tile>(child, std::move(submap));
  });
  for (const absl::Status& status : statuses) {
    if (!status.ok()) return status;
  }
  for (const std::shared_ptr<Tile>& child : children) {
    absl::MutexLock child_lock(&child->mutex);
    Touch(*child);
    Account(*child);
  }
  {
    absl::MutexLock leaf_lock(&leaf->mutex);
    Retire(*leaf);
  }
  // A marker without observations replaces the leaf in the index; the leaf itself is freed
  // when the last query holding it is done.
  auto marker = std::make_shared<Tile>(key, Submap(current->PrototypeFor(key), submap_options_),
                                       /*is_split=*/true);
  absl::MutexLock lock(&mutex_);
  for (std::shared_ptr<Tile>& child : children) tiles_[child->key] = std::move(child);
  tiles_[key] = std::move(marker);
  return absl::OkStatus();
}

// Beyond the margin an expert's weight fades to 0 over this fraction of the margin.
constexpr double kFadeFraction = 0.5;

namespace {

// The committee weight of a leaf at Chebyshev `distance` from a query: 1 within the margin,
// then a smoothstep to 0 over the fade; `derivative` (if not null) gets d weight / d distance.
double FadeWeight(double distance, double margin, double* derivative = nullptr) {
  if (derivative != nullptr) *derivative = 0.0;
  if (distance <= margin) return 1.0;
  const double t = std::min(1.0, (distance - margin) / (kFadeFraction * margin));
  if (derivative != nullptr && t < 1.0)
    *derivative = -6.0 * t * (1.0 - t) / (kFadeFraction * margin);
  return 1.0 - t * t * (3.0 - 2.0 * t);
}

// Gives query q a slot in `tile`'s list of queries (adding the tile as an expert the first
// time); the caller pushes the slot's weight.
void AddSlot(const std::shared_ptr<Tile>& tile, int q,
             std::unordered_map<const Tile*, int>* expert_index, QueryExperts* experts, int* slot) {
  auto [entry, inserted] = expert_index->try_emplace(tile.get(), experts->tiles.size());
  if (inserted) {
    experts->tiles.push_back(tile);
    experts->queries.emplace_back();
    experts->slots.emplace_back();
  }
  experts->queries[entry->second].push_back(q);
  experts->slots[entry->second].push_back((*slot)++);
}

// The Chebyshev distance from the point (x, y) to the square [x0, x1] x [y0, y1].
double SquareDistance(double x, double y, double x0, double y0, double x1, double y1) {
  return std::max(std::max({x0 - x, 0.0, x - x1}), std::max({y0 - y, 0.0, y - y1}));
}

}  // namespace

QueryExperts TileIndex::CollectExperts(const Eigen::Ref<const Eigen::Matrix2Xd>& points,
                                       double margin, bool with_weight_gradients) const {
  const int m = static_cast<int>(points.cols());
  QueryExperts experts;
  experts.offsets.assign(m + 1, 0);
  absl::ReaderMutexLock lock(&mutex_);
  experts.model = model_;
  std::unordered_map<const Tile*, int> expert_index;
  std::vector<Tile*> found;
  int slot = 0;
  for (int q = 0; q < m; ++q) {
    const double x = points(0, q), y = points(1, q);
    found.clear();
    const double reach = (1.0 + kFadeFraction) * margin;
    CollectLeavesLocked({x - reach, y - reach, x + reach, y + reach}, &found);
    experts.offsets[q] = slot;
    for (Tile* tile : found) {
      // Distance from the point to the leaf's square.
      const double side = SideAt(tile->key.level);
      const double dx = std::max({tile->key.x * side - x, 0.0, x - (tile->key.x + 1) * side});
      const double dy = std::max({tile->key.y * side - y, 0.0, y - (tile->key.y + 1) * side});
      double d_weight;  // d weight / d distance
      experts.weights.push_back(FadeWeight(std::max(dx, dy), margin, &d_weight));
      if (with_weight_gradients) {
        // The distance is the larger of the axis distances; each grows away from the square.
        double gx = 0.0, gy = 0.0;
        if (dx >= dy && dx > 0.0) gx = x < tile->key.x * side ? -1.0 : 1.0;
        if (dy > dx && dy > 0.0) gy = y < tile->key.y * side ? -1.0 : 1.0;
        experts.weight_gradients.push_back(d_weight * gx);
        experts.weight_gradients.push_back(d_weight * gy);
      }
      AddSlot(tiles_.at(tile->key), q, &expert_index, &experts, &slot);
    }
  }
  experts.offsets[m] = slot;
  return experts;
}

QueryExperts TileIndex::CollectSegmentExperts(const Eigen::Ref<const Eigen::Matrix4Xd>& segments,
                                              double margin) const {
  const int m = static_cast<int>(segments.cols());
  QueryExperts experts;
  experts.offsets.assign(m + 1, 0);
  absl::ReaderMutexLock lock(&mutex_);
  experts.model = model_;
  std::unordered_map<const Tile*, int> expert_index;
  std::vector<Tile*> found;
  const double reach = (1.0 + kFadeFraction) * margin;
  int slot = 0;
  for (int q = 0; q < m; ++q) {
    const double ax = segments(0, q), ay = segments(1, q), bx = segments(2, q), by = segments(3, q);
    // The leaves near pieces of at most a tile's side (a long diagonal's bounding box would hold
    // far more), each once.
    found.clear();
    const int pieces =
        std::max(1, static_cast<int>(std::ceil(std::hypot(bx - ax, by - ay) / tile_size_)));
    for (int p = 0; p < pieces; ++p) {
      const double t0 = static_cast<double>(p) / pieces, t1 = static_cast<double>(p + 1) / pieces;
      const double x0 = ax + t0 * (bx - ax), y0 = ay + t0 * (by - ay);
      const double x1 = ax + t1 * (bx - ax), y1 = ay + t1 * (by - ay);
      CollectLeavesLocked({std::min(x0, x1) - reach, std::min(y0, y1) - reach,
                           std::max(x0, x1) + reach, std::max(y0, y1) + reach},
                          &found);
    }
    std::sort(found.begin(), found.end(),
              [](const Tile* a, const Tile* b) { return a->key < b->key; });
    found.erase(std::unique(found.begin(), found.end()), found.end());
    experts.offsets[q] = slot;
    for (Tile* tile : found) {
      const double side = SideAt(tile->key.level);
      const double sx0 = tile->key.x * side, sy0 = tile->key.y * side;
      const double sx1 = sx0 + side, sy1 = sy0 + side;
      // The distance along the segment is convex in t (a maximum of convex functions): ternary
      // search for its minimum.
      auto distance_at = [&](double t) {
        return SquareDistance(ax + t * (bx - ax), ay + t * (by - ay), sx0, sy0, sx1, sy1);
      };
      double low = 0.0, high = 1.0;
      for (int iteration = 0; iteration < 100; ++iteration) {
        const double a = low + (high - low) / 3.0, b = high - (high - low) / 3.0;
        if (distance_at(a) <= distance_at(b)) {
          high = b;
        } else {
          low = a;
        }
      }
      const double distance =
          std::min({distance_at(0.0), distance_at(1.0), distance_at(0.5 * (low + high))});
      if (distance > reach) continue;
      experts.weights.push_back(FadeWeight(distance, margin));
      AddSlot(tiles_.at(tile->key), q, &expert_index, &experts, &slot);
    }
  }
  experts.offsets[m] = slot;
  return experts;
}

}  // namespace gpmap::map_internal
