// ClassLayer: what occupies a point — wall, furniture, person, ... — learned from laser beams
// that carry a class label, with Reid's multi-class GP (multiclass.h, thesis 2.7.1). The
// occupancy map owns one when OccupancyMapOptions::classes.num_classes > 0.
//
//   labelled hits ─► the level-0 tile that holds them (tile_size squares, as the map's)
//                    thinned: a hit closer than min_spacing to a kept hit of its class is
//                    dropped; at most max_points_per_tile per tile (then new hits are dropped)
//   query        ─► the tile of the point: a multi-class GP over the tile's hits and its
//                    neighbours' hits within `margin` of the tile, fitted lazily and cached
//                    until one of those tiles changes ─► softmax probabilities (eq 2.78)
//
// The probabilities are those of the classes given that the point is occupied; a point whose
// tile and neighbourhood hold no labelled hit gets NaN. Classes are 1..num_classes in scans
// (0 = no label) and rows 0..num_classes-1 here.
//
// Thread-safety: every method may be called from any thread; one internal mutex serialises
// them (queries that fit a tile's GP hold it for milliseconds). Ownership: owns its data.
#ifndef GPMAP_MAP_CLASS_LAYER_H_
#define GPMAP_MAP_CLASS_LAYER_H_

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/multiclass.h"

namespace gpmap {

struct ClassLayerOptions {
  int num_classes = 0;  // 0: no class layer
  // Kernel expression (kernel_spec.h) every class starts from (eq 2.73 averages them).
  std::string kernel = "matern3(ell=0.5,sf2=1)";
  double min_spacing = 0.1;  // metres between kept hits of one class
  double margin = 0.5;       // metres of neighbouring tiles a tile's GP also sees
  int max_points_per_tile = 200;

  absl::Status Validate() const;
};

class ClassLayer {
 public:
  // Errors: Validate()'s, kInvalidArgument for a kernel expression that does not parse.
  static absl::StatusOr<std::unique_ptr<ClassLayer>> Create(const ClassLayerOptions& options,
                                                            double tile_size);

  const ClassLayerOptions& options() const { return options_; }

  // Labelled hits: one point per column, labels in [0, num_classes). Errors: kInvalidArgument
  // for a label out of range or a non-finite point (nothing is added).
  absl::Status Add(const Eigen::Ref<const Eigen::Matrix2Xd>& points,
                   const std::vector<int>& labels);

  // num_classes x m probabilities; NaN columns where no labelled hit is near. Errors:
  // kInvalidArgument for non-finite points; kFailedPrecondition if a tile's GP cannot be fitted.
  absl::StatusOr<Eigen::MatrixXd> Query(const Eigen::Ref<const Eigen::Matrix2Xd>& points) const;

  std::int64_t num_points() const;
  // Sets every class's kernel parameters (MulticlassGaussianProcess::SetHyperparameters order).
  // Errors: kInvalidArgument for a wrong size or non-finite values.
  absl::Status SetHyperparameters(const Eigen::VectorXd& hyperparameters);
  Eigen::VectorXd hyperparameters() const;
  // A multi-class GP at the current hyperparameters fitted to a uniform random sample of at
  // most `size` kept hits, for learning them (eq 2.80). Errors: kFailedPrecondition with fewer
  // than two hits or only one class among them; the fit's errors.
  absl::StatusOr<MulticlassGaussianProcess> SampleForLearning(int size, std::uint64_t seed) const;
  void Reset();

  // Appends the kept hits and hyperparameters; Deserialize reads them back (same options).
  void Serialize(std::string* out) const;
  absl::Status Deserialize(std::string_view* in);

 private:
  struct Tile {
    std::vector<Eigen::Vector2d> points;
    std::vector<int> labels;
  };
  using Key = std::pair<int, int>;
  ClassLayer(const ClassLayerOptions& options, double tile_size,
             MulticlassGaussianProcess prototype);
  Key KeyAt(double x, double y) const;
  // The fitted GP of a tile (cached), or null if no labelled hit is near. Caller holds mutex_.
  absl::StatusOr<const MulticlassGaussianProcess*> GpForLocked(const Key& key) const;

  const ClassLayerOptions options_;
  const double tile_size_;
  MulticlassGaussianProcess prototype_;
  mutable std::mutex mutex_;
  std::map<Key, Tile> tiles_;
  std::int64_t num_points_ = 0;
  mutable std::map<Key, std::unique_ptr<MulticlassGaussianProcess>> fitted_;  // valid cache entries
};

}  // namespace gpmap

#endif  // GPMAP_MAP_CLASS_LAYER_H_
