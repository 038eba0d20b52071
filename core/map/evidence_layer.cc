#include "evidence_layer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <set>

#include "byte_io.h"

namespace gpmap::map_internal {
namespace {

// Each opinion is squeezed affinely into [kFloor, 1 - kFloor] before its logit: finite for a p
// of 0 or 1, and smooth in p (a clip would put a kink in the calibration's objective wherever a
// record's p crosses it, and its Newton polish would stop short of the optimum).
constexpr double kFloor = 1e-4;
double Squeeze(double p) { return kFloor + (1.0 - 2.0 * kFloor) * std::clamp(p, 0.0, 1.0); }

std::int64_t FloorIndex(double value, double side) {
  return static_cast<std::int64_t>(std::floor(value / side));
}

// Floor division by a positive divisor.
std::int32_t BlockOf(std::int64_t cell) {
  const std::int64_t block = EvidenceLayer::kBlock;
  return static_cast<std::int32_t>(cell >= 0 ? cell / block : -((-cell + block - 1) / block));
}

// The centroid of the points in each voxel of side `leaf` (voxels at multiples of it), in
// voxel order; the points as they are for leaf 0.
std::vector<Eigen::Vector2d> Downsample(const std::vector<Eigen::Vector2d>& points, double leaf) {
  if (leaf <= 0.0) return points;
  std::map<std::pair<std::int64_t, std::int64_t>, std::pair<Eigen::Vector2d, int>> voxels;
  for (const Eigen::Vector2d& p : points) {
    auto& [sum, count] = voxels
                             .try_emplace({FloorIndex(p.x(), leaf), FloorIndex(p.y(), leaf)},
                                          Eigen::Vector2d::Zero(), 0)
                             .first->second;
    sum += p;
    ++count;
  }
  std::vector<Eigen::Vector2d> centroids;
  centroids.reserve(voxels.size());
  for (const auto& [key, value] : voxels) centroids.push_back(value.first / value.second);
  return centroids;
}

double Logit(double p) { return std::log(p / (1.0 - p)); }

}  // namespace

double SparseKernel(double distance, double length, double sf2) {
  const double r = distance / length;
  if (!(r < 1.0)) return 0.0;
  constexpr double kTwoPi = 2.0 * std::numbers::pi;
  const double k =
      sf2 * ((2.0 + std::cos(kTwoPi * r)) * (1.0 - r) / 3.0 + std::sin(kTwoPi * r) / kTwoPi);
  return std::max(k, 0.0);
}

namespace {

// g(r) = SparseKernel(r, 1) on [0, 1] as its interpolant at the kTerms Chebyshev points of the
// first kind (coefficients by the discrete cosine sum), evaluated by Clenshaw's recurrence. g is
// smooth on [0, 1], so the coefficients fall to rounding by the twentieth.
class SparseProfile {
 public:
  SparseProfile() {
    std::array<double, kTerms> values;
    for (int k = 0; k < kTerms; ++k)
      values[k] = SparseKernel(0.5 * (1.0 + std::cos(std::numbers::pi * (k + 0.5) / kTerms)), 1.0);
    for (int j = 0; j < kTerms; ++j) {
      double sum = 0.0;
      for (int k = 0; k < kTerms; ++k)
        sum += values[k] * std::cos(std::numbers::pi * j * (k + 0.5) / kTerms);
      coefficients_[j] = (j == 0 ? 1.0 : 2.0) * sum / kTerms;
    }
  }
  // r in [0, 1].
  double operator()(double r) const {
    const double x = 2.0 * r - 1.0, twice = 2.0 * x;
    double b1 = 0.0, b2 = 0.0;
    for (int j = kTerms - 1; j >= 1; --j) {
      const double b0 = coefficients_[j] + twice * b1 - b2;
      b2 = b1;
      b1 = b0;
    }
    return std::max(0.0, coefficients_[0] + x * b1 - b2);
  }

 private:
  static constexpr int kTerms = 20;
  std::array<double, kTerms> coefficients_;
};

const SparseProfile kSparseProfile;

}  // namespace

double InterpolatedSparseKernel(double distance, double length) {
  const double r = distance / length;
  return r < 1.0 ? kSparseProfile(r) : 0.0;
}

double PoolProbabilities(double gp, double evidence, double weight,
                         std::array<double, 3>* derivative) {
  const double g = Squeeze(gp);
  const double e = Squeeze(evidence);
  const double logit_g = Logit(g), logit_e = Logit(e);
  const double z = (1.0 - weight) * logit_g + weight * logit_e;
  const double pooled = 1.0 / (1.0 + std::exp(-z));
  if (derivative != nullptr) {
    const double dz = pooled * (1.0 - pooled);
    constexpr double kSlope = 1.0 - 2.0 * kFloor;
    (*derivative)[0] = dz * (1.0 - weight) * kSlope / (g * (1.0 - g));
    (*derivative)[1] = dz * weight * kSlope / (e * (1.0 - e));
    (*derivative)[2] = dz * (logit_e - logit_g);
  }
  return pooled;
}

EvidenceLayer::EvidenceLayer(EvidenceOptions options, double tile_size, int max_points_per_scan)
    : options_(std::move(options)),
      tile_size_(tile_size),
      max_points_per_scan_(max_points_per_scan) {}

std::vector<TileKey> EvidenceLayer::AddScan(const Eigen::Vector2d& origin,
                                            const Eigen::Ref<const Eigen::Matrix2Xd>& hits) {
  std::vector<Eigen::Vector2d> returns(hits.cols());
  for (Eigen::Index i = 0; i < hits.cols(); ++i) returns[i] = hits.col(i);
  returns = Downsample(returns, options_.downsample);
  // BGKOctoMap's beam sampling: d = f, 2f, ... while d < l, then l - f if l > f, and the sensor.
  // Averaged per voxel (downsample > 0), each point counts once, as there. Without averaging,
  // the sensor counts once per scan and a free point d short of the return counts
  // min(1, d / f): a point appears with weight 0 as the beam grows past it, so that p is
  // continuous in the data (a range that differs by rounding changes p by rounding).
  std::vector<Eigen::Vector2d> free;
  std::vector<double> free_weight;
  const double f = options_.free_spacing;
  const bool averaged = options_.downsample > 0.0;
  if (!averaged && !returns.empty()) {
    free.push_back(origin);
    free_weight.push_back(1.0);
  }
  for (const Eigen::Vector2d& hit : returns) {
    if (static_cast<int>(free.size()) >= max_points_per_scan_) break;
    if (averaged) {
      free.push_back(origin);
      free_weight.push_back(1.0);
    }
    const Eigen::Vector2d delta = hit - origin;
    const double length = delta.norm();
    if (!(length > 0.0)) continue;
    const Eigen::Vector2d unit = delta / length;
    for (int k = 1; k * f < length && static_cast<int>(free.size()) < max_points_per_scan_; ++k) {
      free.push_back(origin + unit * (k * f));
      free_weight.push_back(std::min(1.0, (length - k * f) / f));
    }
    if (length > f) {
      free.push_back(origin + unit * (length - f));
      free_weight.push_back(std::min(1.0, (length - f) / f));
    }
  }
  if (averaged) {
    free = Downsample(free, options_.downsample);
    free_weight.assign(free.size(), 1.0);
  }

  const double resolution = options_.resolution, length = options_.length;
  const double length_squared = length * length;
  std::set<TileKey> changed;
  absl::MutexLock lock(&mutex_);
  BlockKey cached_key{0, 0};
  Block* cached = nullptr;
  const std::int64_t max_blocks =
      options_.max_bytes > 0 ? options_.max_bytes / static_cast<std::int64_t>(sizeof(Block))
                             : std::numeric_limits<std::int64_t>::max();
  // The returns (label 1, weight 1), then the free points (label 0).
  const std::size_t total = returns.size() + free.size();
  TileKey last_tile{-1, 0, 0};  // no tile's (levels count from 0)
  for (std::size_t n = 0; n < total; ++n) {
    const bool hit = n < returns.size();
    const Eigen::Vector2d& point = hit ? returns[n] : free[n - returns.size()];
    const double label = hit ? 1.0 : 0.0;
    const double weight = hit ? 1.0 : free_weight[n - returns.size()];
    bool refused = false;
    // Cells whose centre (i + 1/2) resolution lies within `length` of the point.
    const std::int64_t i0 =
        static_cast<std::int64_t>(std::ceil((point.x() - length) / resolution - 0.5));
    const std::int64_t i1 =
        static_cast<std::int64_t>(std::floor((point.x() + length) / resolution - 0.5));
    const std::int64_t j0 =
        static_cast<std::int64_t>(std::ceil((point.y() - length) / resolution - 0.5));
    const std::int64_t j1 =
        static_cast<std::int64_t>(std::floor((point.y() + length) / resolution - 0.5));
    for (std::int64_t i = i0; i <= i1; ++i) {
      const double cx = (i + 0.5) * resolution;
      for (std::int64_t j = j0; j <= j1; ++j) {
        const double cy = (j + 0.5) * resolution;
        const double dx = cx - point.x(), dy = cy - point.y();
        const double squared = dx * dx + dy * dy;
        if (!(squared < length_squared)) continue;  // beyond the support: k = 0
        const double k = weight * InterpolatedSparseKernel(std::sqrt(squared), length);
        if (k <= 0.0) continue;
        const BlockKey key{BlockOf(i), BlockOf(j)};
        if (cached == nullptr || key != cached_key) {
          auto found = blocks_.find(key);
          if (found == blocks_.end()) {
            if (static_cast<std::int64_t>(blocks_.size()) >= max_blocks) {
              refused = true;
              continue;
            }
            found = blocks_.emplace(key, std::make_unique<Block>()).first;
          }
          cached = found->second.get();
          cached_key = key;
        }
        const std::size_t c =
            static_cast<std::size_t>(i - std::int64_t{key.first} * kBlock) * kBlock +
            static_cast<std::size_t>(j - std::int64_t{key.second} * kBlock);
        cached->a[c] += static_cast<float>(k * label);
        cached->b[c] += static_cast<float>(k * (1.0 - label));
        // Neighbouring cells are nearly always in the tile of the cell before.
        const TileKey tile{0, static_cast<int>(std::floor(cx / tile_size_)),
                           static_cast<int>(std::floor(cy / tile_size_))};
        if (tile != last_tile) last_tile = *changed.insert(tile).first;
      }
    }
    refused_points_ += refused ? 1 : 0;
  }
  return {changed.begin(), changed.end()};
}

std::pair<double, double> EvidenceLayer::Counts(std::int64_t i, std::int64_t j,
                                                BlockCache* cache) const {
  const BlockKey key{BlockOf(i), BlockOf(j)};
  if (!cache->valid || cache->key != key) {
    const auto found = blocks_.find(key);
    *cache = {true, key, found == blocks_.end() ? nullptr : found->second.get()};
  }
  if (cache->block == nullptr) return {0.0, 0.0};
  const std::size_t c = static_cast<std::size_t>(i - std::int64_t{key.first} * kBlock) * kBlock +
                        static_cast<std::size_t>(j - std::int64_t{key.second} * kBlock);
  return {cache->block->a[c], cache->block->b[c]};
}

void EvidenceLayer::Probability(const Eigen::Ref<const Eigen::Matrix2Xd>& points,
                                Eigen::VectorXd* p, Eigen::Matrix2Xd* gradient) const {
  const Eigen::Index m = points.cols();
  p->resize(m);
  if (gradient != nullptr) gradient->resize(2, m);
  const double resolution = options_.resolution, prior = options_.prior;
  absl::ReaderMutexLock lock(&mutex_);
  BlockCache cache;
  for (Eigen::Index q = 0; q < m; ++q) {
    // Bilinear between the centres of cells (i, j) .. (i + 1, j + 1).
    const double u = points(0, q) / resolution - 0.5, v = points(1, q) / resolution - 0.5;
    if (!(std::abs(u) < kMaxCell && std::abs(v) < kMaxCell)) {
      // Beyond every cell a scan can reach (OccupancyMapOptions::Validate): the prior's p.
      (*p)[q] = 0.5;
      if (gradient != nullptr) gradient->col(q).setZero();
      continue;
    }
    const double fu = std::floor(u), fv = std::floor(v);
    const std::int64_t i = static_cast<std::int64_t>(fu), j = static_cast<std::int64_t>(fv);
    const double s = u - fu, t = v - fv;
    const auto [a00, b00] = Counts(i, j, &cache);
    const auto [a10, b10] = Counts(i + 1, j, &cache);
    const auto [a01, b01] = Counts(i, j + 1, &cache);
    const auto [a11, b11] = Counts(i + 1, j + 1, &cache);
    const double a =
        prior + (1 - s) * (1 - t) * a00 + s * (1 - t) * a10 + (1 - s) * t * a01 + s * t * a11;
    const double b =
        prior + (1 - s) * (1 - t) * b00 + s * (1 - t) * b10 + (1 - s) * t * b01 + s * t * b11;
    (*p)[q] = a / (a + b);
    if (gradient != nullptr) {
      const double da_dx = ((1 - t) * (a10 - a00) + t * (a11 - a01)) / resolution;
      const double db_dx = ((1 - t) * (b10 - b00) + t * (b11 - b01)) / resolution;
      const double da_dy = ((1 - s) * (a01 - a00) + s * (a11 - a10)) / resolution;
      const double db_dy = ((1 - s) * (b01 - b00) + s * (b11 - b10)) / resolution;
      const double total2 = (a + b) * (a + b);
      (*gradient)(0, q) = (b * da_dx - a * db_dx) / total2;
      (*gradient)(1, q) = (b * da_dy - a * db_dy) / total2;
    }
  }
}

void EvidenceLayer::Clear() {
  absl::MutexLock lock(&mutex_);
  blocks_.clear();
  refused_points_ = 0;
}

std::int64_t EvidenceLayer::refused_points() const {
  absl::ReaderMutexLock lock(&mutex_);
  return refused_points_;
}

std::int64_t EvidenceLayer::cells() const {
  absl::ReaderMutexLock lock(&mutex_);
  return static_cast<std::int64_t>(blocks_.size()) * kBlock * kBlock;
}

std::int64_t EvidenceLayer::bytes() const {
  absl::ReaderMutexLock lock(&mutex_);
  return static_cast<std::int64_t>(blocks_.size()) * static_cast<std::int64_t>(sizeof(Block));
}

void EvidenceLayer::Serialize(std::string* out) const {
  absl::ReaderMutexLock lock(&mutex_);
  PutBytes<std::uint32_t>(out, static_cast<std::uint32_t>(blocks_.size()));
  for (const auto& [key, block] : blocks_) {
    PutBytes<std::int32_t>(out, key.first);
    PutBytes<std::int32_t>(out, key.second);
    for (std::size_t c = 0; c < block->a.size(); ++c) {
      PutBytes<float>(out, block->a[c]);
      PutBytes<float>(out, block->b[c]);
    }
  }
}

absl::Status EvidenceLayer::Deserialize(std::string_view* in) {
  absl::MutexLock lock(&mutex_);
  blocks_.clear();
  std::uint32_t count = 0;
  if (!TakeBytes(in, &count)) return absl::DataLossError("snapshot evidence: truncated");
  // Each block takes its key and kBlock^2 pairs: a count the payload cannot hold is corrupt.
  constexpr std::size_t kBlockBytes =
      2 * sizeof(std::int32_t) + 2 * sizeof(float) * kBlock * kBlock;
  if (count > in->size() / kBlockBytes) return absl::DataLossError("snapshot evidence: truncated");
  for (std::uint32_t n = 0; n < count; ++n) {
    BlockKey key;
    TakeBytes(in, &key.first);
    TakeBytes(in, &key.second);
    auto block = std::make_unique<Block>();
    for (std::size_t c = 0; c < block->a.size(); ++c) {
      TakeBytes(in, &block->a[c]);
      TakeBytes(in, &block->b[c]);
      if (!std::isfinite(block->a[c]) || !std::isfinite(block->b[c]) || block->a[c] < 0.0 ||
          block->b[c] < 0.0) {
        blocks_.clear();
        return absl::DataLossError("snapshot evidence: a count is negative or not finite");
      }
    }
    if (!blocks_.emplace(key, std::move(block)).second) {
      blocks_.clear();
      return absl::DataLossError("snapshot evidence: a block appears twice");
    }
  }
  return absl::OkStatus();
}

}  // namespace gpmap::map_internal
