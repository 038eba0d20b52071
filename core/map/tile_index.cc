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
                     std::shared_ptr<const MapModel> model)
    : tile_size_(tile_size),
      max_split_depth_(max_split_depth),
      submap_options_(submap_options),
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
  absl::MutexLock lock(&mutex_);
  tiles_.clear();
  for (std::shared_ptr<Tile>& tile : cells) tiles_.emplace(tile->key, std::move(tile));
}

void TileIndex::Clear() {
  absl::MutexLock lock(&mutex_);
  tiles_.clear();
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

QueryExperts TileIndex::CollectExperts(const Eigen::Ref<const Eigen::Matrix2Xd>& points,
                                       double margin) const {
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
      const double distance = std::max(dx, dy);
      double weight = 1.0;
      if (distance > margin) {
        const double t = std::min(1.0, (distance - margin) / (kFadeFraction * margin));
        weight = 1.0 - t * t * (3.0 - 2.0 * t);  // smoothstep from 1 to 0
      }
      experts.weights.push_back(weight);
      auto [entry, inserted] = expert_index.try_emplace(tile, experts.tiles.size());
      if (inserted) {
        experts.tiles.push_back(tiles_.at(tile->key));
        experts.queries.emplace_back();
        experts.slots.emplace_back();
      }
      experts.queries[entry->second].push_back(q);
      experts.slots[entry->second].push_back(slot++);
    }
  }
  experts.offsets[m] = slot;
  return experts;
}

}  // namespace gpmap::map_internal
