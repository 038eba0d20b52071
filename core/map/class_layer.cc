#include "gpmap/map/class_layer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

#include "byte_io.h"
#include "gpmap/gp/kernel_spec.h"

namespace gpmap {

using map_internal::PutBytes;
using map_internal::TakeBytes;

absl::Status ClassLayerOptions::Validate() const {
  if (num_classes < 0 || num_classes == 1 || num_classes > 255) {
    return absl::InvalidArgumentError("classes.num_classes must be 0 (off) or 2..255");
  }
  if (!(min_spacing >= 0.0) || !std::isfinite(min_spacing)) {
    return absl::InvalidArgumentError("classes.min_spacing must be >= 0");
  }
  if (!(margin >= 0.0) || !std::isfinite(margin))
    return absl::InvalidArgumentError("classes.margin must be >= 0");
  if (max_points_per_tile < 1)
    return absl::InvalidArgumentError("classes.max_points_per_tile must be >= 1");
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ClassLayer>> ClassLayer::Create(const ClassLayerOptions& options,
                                                               double tile_size) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  if (options.num_classes == 0)
    return absl::InvalidArgumentError("a class layer needs num_classes >= 2");
  absl::StatusOr<std::unique_ptr<Kernel>> kernel = ParseKernelSpec(options.kernel, 2);
  if (!kernel.ok())
    return absl::InvalidArgumentError("classes.kernel: " + std::string(kernel.status().message()));
  absl::StatusOr<MulticlassGaussianProcess> prototype =
      MulticlassGaussianProcess::Create(**kernel, options.num_classes);
  if (!prototype.ok()) return prototype.status();
  return std::unique_ptr<ClassLayer>(new ClassLayer(options, tile_size, std::move(*prototype)));
}

ClassLayer::ClassLayer(const ClassLayerOptions& options, double tile_size,
                       MulticlassGaussianProcess prototype)
    : options_(options), tile_size_(tile_size), prototype_(std::move(prototype)) {}

ClassLayer::Key ClassLayer::KeyAt(double x, double y) const {
  return {static_cast<int>(std::floor(x / tile_size_)),
          static_cast<int>(std::floor(y / tile_size_))};
}

absl::Status ClassLayer::Add(const Eigen::Ref<const Eigen::Matrix2Xd>& points,
                             const std::vector<int>& labels) {
  if (static_cast<Eigen::Index>(labels.size()) != points.cols()) {
    return absl::InvalidArgumentError("one label per point is needed");
  }
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    if (!points.col(i).allFinite())
      return absl::InvalidArgumentError("labelled hits must be finite");
    if (labels[i] < 0 || labels[i] >= options_.num_classes) {
      return absl::InvalidArgumentError("class " + std::to_string(labels[i] + 1) + " outside 1.." +
                                        std::to_string(options_.num_classes));
    }
  }
  const double spacing2 = options_.min_spacing * options_.min_spacing;
  std::lock_guard lock(mutex_);
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const Key key = KeyAt(points(0, i), points(1, i));
    Tile& tile = tiles_[key];
    if (static_cast<int>(tile.points.size()) >= options_.max_points_per_tile) continue;
    bool near = false;
    for (size_t k = 0; k < tile.points.size() && !near; ++k) {
      near =
          tile.labels[k] == labels[i] && (tile.points[k] - points.col(i)).squaredNorm() < spacing2;
    }
    if (near) continue;
    tile.points.emplace_back(points.col(i));
    tile.labels.push_back(labels[i]);
    ++num_points_;
    // This tile's GP and its neighbours' (which see its hits within the margin) are stale.
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) fitted_.erase({key.first + dx, key.second + dy});
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<const MulticlassGaussianProcess*> ClassLayer::GpForLocked(const Key& key) const {
  if (auto it = fitted_.find(key); it != fitted_.end()) return it->second.get();
  const double min_x = key.first * tile_size_ - options_.margin,
               max_x = (key.first + 1) * tile_size_ + options_.margin;
  const double min_y = key.second * tile_size_ - options_.margin,
               max_y = (key.second + 1) * tile_size_ + options_.margin;
  std::vector<Eigen::Vector2d> points;
  std::vector<int> labels;
  for (int dx = -1; dx <= 1; ++dx) {
    for (int dy = -1; dy <= 1; ++dy) {
      auto it = tiles_.find({key.first + dx, key.second + dy});
      if (it == tiles_.end()) continue;
      for (size_t k = 0; k < it->second.points.size(); ++k) {
        const Eigen::Vector2d& p = it->second.points[k];
        if (p.x() >= min_x && p.x() <= max_x && p.y() >= min_y && p.y() <= max_y) {
          points.push_back(p);
          labels.push_back(it->second.labels[k]);
        }
      }
    }
  }
  if (points.empty()) return nullptr;
  Eigen::Matrix2Xd inputs(2, points.size());
  for (size_t k = 0; k < points.size(); ++k) inputs.col(static_cast<Eigen::Index>(k)) = points[k];
  auto gp = std::make_unique<MulticlassGaussianProcess>(prototype_);
  if (absl::Status status = gp->Fit(inputs, labels); !status.ok()) return status;
  const MulticlassGaussianProcess* result = gp.get();
  fitted_[key] = std::move(gp);
  return result;
}

absl::StatusOr<Eigen::MatrixXd> ClassLayer::Query(
    const Eigen::Ref<const Eigen::Matrix2Xd>& points) const {
  if (!points.allFinite()) return absl::InvalidArgumentError("query points must be finite");
  Eigen::MatrixXd out(options_.num_classes, points.cols());
  // Points grouped by tile: one prediction per tile.
  std::map<Key, std::vector<Eigen::Index>> by_tile;
  for (Eigen::Index i = 0; i < points.cols(); ++i)
    by_tile[KeyAt(points(0, i), points(1, i))].push_back(i);
  std::lock_guard lock(mutex_);
  for (const auto& [key, indices] : by_tile) {
    absl::StatusOr<const MulticlassGaussianProcess*> gp = GpForLocked(key);
    if (!gp.ok()) return gp.status();
    if (*gp == nullptr) {
      for (Eigen::Index i : indices)
        out.col(i).setConstant(std::numeric_limits<double>::quiet_NaN());
      continue;
    }
    Eigen::MatrixXd block(2, indices.size());
    for (size_t k = 0; k < indices.size(); ++k)
      block.col(static_cast<Eigen::Index>(k)) = points.col(indices[k]);
    absl::StatusOr<MulticlassPrediction> prediction = (*gp)->Predict(block);
    if (!prediction.ok()) return prediction.status();
    for (size_t k = 0; k < indices.size(); ++k)
      out.col(indices[k]) = prediction->probability.col(static_cast<Eigen::Index>(k));
  }
  return out;
}

std::int64_t ClassLayer::num_points() const {
  std::lock_guard lock(mutex_);
  return num_points_;
}

absl::Status ClassLayer::SetHyperparameters(const Eigen::VectorXd& hyperparameters) {
  std::lock_guard lock(mutex_);
  if (absl::Status status = prototype_.SetHyperparameters(hyperparameters); !status.ok())
    return status;
  fitted_.clear();
  return absl::OkStatus();
}

Eigen::VectorXd ClassLayer::hyperparameters() const {
  std::lock_guard lock(mutex_);
  return prototype_.hyperparameters();
}

absl::StatusOr<MulticlassGaussianProcess> ClassLayer::SampleForLearning(int size,
                                                                        std::uint64_t seed) const {
  std::vector<Eigen::Vector2d> points;
  std::vector<int> labels;
  MulticlassGaussianProcess gp = [&] {
    std::lock_guard lock(mutex_);
    for (const auto& [key, tile] : tiles_) {
      points.insert(points.end(), tile.points.begin(), tile.points.end());
      labels.insert(labels.end(), tile.labels.begin(), tile.labels.end());
    }
    return prototype_;
  }();
  std::vector<int> order(points.size());
  std::iota(order.begin(), order.end(), 0);
  std::mt19937_64 random(seed);
  std::shuffle(order.begin(), order.end(), random);
  order.resize(std::min<size_t>(order.size(), static_cast<size_t>(std::max(size, 0))));
  std::vector<int> sampled_labels;
  Eigen::Matrix2Xd inputs(2, order.size());
  for (size_t k = 0; k < order.size(); ++k) {
    inputs.col(static_cast<Eigen::Index>(k)) = points[order[k]];
    sampled_labels.push_back(labels[order[k]]);
  }
  const bool two_classes = std::any_of(sampled_labels.begin(), sampled_labels.end(),
                                       [&](int label) { return label != sampled_labels.front(); });
  if (sampled_labels.size() < 2 || !two_classes) {
    return absl::FailedPreconditionError("fewer than two classes among the labelled hits");
  }
  if (absl::Status status = gp.Fit(inputs, sampled_labels); !status.ok()) return status;
  return gp;
}

void ClassLayer::Reset() {
  std::lock_guard lock(mutex_);
  tiles_.clear();
  fitted_.clear();
  num_points_ = 0;
}

void ClassLayer::Serialize(std::string* out) const {
  std::lock_guard lock(mutex_);
  const Eigen::VectorXd h = prototype_.hyperparameters();
  PutBytes<std::uint32_t>(out, static_cast<std::uint32_t>(h.size()));
  for (Eigen::Index i = 0; i < h.size(); ++i) PutBytes<double>(out, h[i]);
  PutBytes<std::uint64_t>(out, tiles_.size());
  for (const auto& [key, tile] : tiles_) {
    PutBytes<std::int32_t>(out, key.first);
    PutBytes<std::int32_t>(out, key.second);
    PutBytes<std::uint32_t>(out, static_cast<std::uint32_t>(tile.points.size()));
    for (size_t k = 0; k < tile.points.size(); ++k) {
      PutBytes<double>(out, tile.points[k].x());
      PutBytes<double>(out, tile.points[k].y());
      PutBytes<std::int32_t>(out, tile.labels[k]);
    }
  }
}

absl::Status ClassLayer::Deserialize(std::string_view* in) {
  const absl::Status truncated = absl::DataLossError("class layer: truncated or corrupt");
  std::uint32_t count = 0;
  if (!TakeBytes(in, &count) ||
      count != static_cast<std::uint32_t>(prototype_.num_hyperparameters()))
    return truncated;
  Eigen::VectorXd h(count);
  for (std::uint32_t i = 0; i < count; ++i) {
    if (!TakeBytes(in, &h[i])) return truncated;
  }
  std::uint64_t tiles = 0;
  if (!TakeBytes(in, &tiles)) return truncated;
  std::map<Key, Tile> read;
  std::int64_t points = 0;
  for (std::uint64_t t = 0; t < tiles; ++t) {
    std::int32_t x, y;
    std::uint32_t n;
    if (!TakeBytes(in, &x) || !TakeBytes(in, &y) || !TakeBytes(in, &n) ||
        n > static_cast<std::uint32_t>(options_.max_points_per_tile)) {
      return truncated;
    }
    Tile& tile = read[{x, y}];
    for (std::uint32_t k = 0; k < n; ++k) {
      double px, py;
      std::int32_t label;
      if (!TakeBytes(in, &px) || !TakeBytes(in, &py) || !TakeBytes(in, &label) || label < 0 ||
          label >= options_.num_classes) {
        return truncated;
      }
      tile.points.emplace_back(px, py);
      tile.labels.push_back(label);
      ++points;
    }
  }
  std::lock_guard lock(mutex_);
  if (absl::Status status = prototype_.SetHyperparameters(h); !status.ok()) return truncated;
  tiles_ = std::move(read);
  fitted_.clear();
  num_points_ = points;
  return absl::OkStatus();
}

}  // namespace gpmap
