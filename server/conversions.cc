#include "conversions.h"

#include <algorithm>
#include <cmath>

namespace gpmap::server {

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

absl::StatusOr<LaserScan> FromProto(const v1::LaserScan& scan) {
  if (scan.source_id().empty()) return absl::InvalidArgumentError("scan has no source_id");
  if (scan.source_id().size() > kMaxSourceIdBytes) {
    return absl::InvalidArgumentError("scan.source_id has " +
                                      std::to_string(scan.source_id().size()) + " bytes; at most " +
                                      std::to_string(kMaxSourceIdBytes));
  }
  for (unsigned char c : scan.source_id()) {
    if (c < 0x20 || c == 0x7f) {
      return absl::InvalidArgumentError("scan.source_id holds a control character");
    }
  }
  if (scan.ranges_size() > kMaxRangesPerScan) {
    return absl::InvalidArgumentError("scan " + scan.source_id() + "/" +
                                      std::to_string(scan.seq()) + " has " +
                                      std::to_string(scan.ranges_size()) + " ranges; at most " +
                                      std::to_string(kMaxRangesPerScan));
  }
  LaserScan out;
  out.source_id = scan.source_id();
  out.seq = scan.seq();
  out.timestamp = scan.timestamp();
  out.pose = {scan.pose().x(), scan.pose().y(), scan.pose().theta()};
  out.angle_min = scan.angle_min();
  out.angle_increment = scan.angle_increment();
  out.range_min = scan.range_min();
  out.range_max = scan.range_max();
  out.ranges.assign(scan.ranges().begin(), scan.ranges().end());
  out.beam_classes.reserve(scan.beam_classes_size());
  for (std::uint32_t c : scan.beam_classes()) {
    out.beam_classes.push_back(c > 1'000'000 ? -1 : static_cast<int>(c));  // -1 fails Validate()
  }
  if (absl::Status status = out.Validate(); !status.ok()) {
    return absl::InvalidArgumentError("scan " + scan.source_id() + "/" +
                                      std::to_string(scan.seq()) + ": " +
                                      std::string(status.message()));
  }
  return out;
}

void ToProto(const LaserScan& scan, v1::LaserScan* out) {
  out->Clear();
  out->set_source_id(scan.source_id);
  out->set_seq(scan.seq);
  out->set_timestamp(scan.timestamp);
  out->mutable_pose()->set_x(scan.pose.x);
  out->mutable_pose()->set_y(scan.pose.y);
  out->mutable_pose()->set_theta(scan.pose.theta);
  out->set_angle_min(static_cast<float>(scan.angle_min));
  out->set_angle_increment(static_cast<float>(scan.angle_increment));
  out->set_range_min(static_cast<float>(scan.range_min));
  out->set_range_max(static_cast<float>(scan.range_max));
  out->mutable_ranges()->Reserve(static_cast<int>(scan.ranges.size()));
  for (double range : scan.ranges) out->add_ranges(static_cast<float>(range));
  for (int c : scan.beam_classes) out->add_beam_classes(static_cast<std::uint32_t>(c));
}

v1::OccupancyClass ToProto(OccupancyClass value) {
  switch (value) {
    case OccupancyClass::kFree:
      return v1::OCCUPANCY_CLASS_FREE;
    case OccupancyClass::kOccupied:
      return v1::OCCUPANCY_CLASS_OCCUPIED;
    case OccupancyClass::kUnknown:
      return v1::OCCUPANCY_CLASS_UNKNOWN;
  }
  return v1::OCCUPANCY_CLASS_UNSPECIFIED;
}

void ToProto(const OccupancyQueryResult& result, v1::QueryPointsResponse* out) {
  out->Clear();
  const int n = static_cast<int>(result.probability.size());
  out->mutable_probability()->Reserve(n);
  out->mutable_mean()->Reserve(n);
  out->mutable_variance()->Reserve(n);
  out->mutable_classes()->Reserve(n);
  for (int i = 0; i < n; ++i) {
    out->add_probability(result.probability[i]);
    out->add_mean(result.mean[i]);
    out->add_variance(result.variance[i]);
    out->add_classes(ToProto(result.classes[i]));
  }
  // Gradients, when the query asked for them: (d/dx, d/dy) per point.
  const auto add_pairs = [n](const Eigen::Matrix2Xd& gradient,
                             google::protobuf::RepeatedField<double>* field) {
    if (gradient.cols() != n) return;
    field->Reserve(2 * n);
    for (int i = 0; i < n; ++i) {
      field->Add(gradient(0, i));
      field->Add(gradient(1, i));
    }
  };
  add_pairs(result.mean_gradient, out->mutable_mean_gradient());
  add_pairs(result.variance_gradient, out->mutable_variance_gradient());
  add_pairs(result.probability_gradient, out->mutable_probability_gradient());
}

absl::StatusOr<GridSpec> FromProto(const v1::GridSpec& grid, std::int64_t max_cells) {
  if (!std::isfinite(grid.min_x()) || !std::isfinite(grid.min_y())) {
    return absl::InvalidArgumentError("grid origin must be finite");
  }
  if (!(grid.resolution() > 0.0) || !std::isfinite(grid.resolution())) {
    return absl::InvalidArgumentError("grid resolution must be positive");
  }
  if (grid.width() == 0 || grid.height() == 0) {
    return absl::InvalidArgumentError("grid width and height must be positive");
  }
  // Both sides are below 2^32, so their product fits in 64 unsigned bits; the sides must also
  // fit an int each.
  const std::uint64_t cells = static_cast<std::uint64_t>(grid.width()) * grid.height();
  if (cells > static_cast<std::uint64_t>(max_cells) || grid.width() > 1'000'000'000u ||
      grid.height() > 1'000'000'000u) {
    return absl::InvalidArgumentError("grid of " + std::to_string(cells) +
                                      " cells is larger than the limit of " +
                                      std::to_string(max_cells));
  }
  // Every cell centre must be a finite number.
  if (!std::isfinite(grid.min_x() + grid.resolution() * grid.width()) ||
      !std::isfinite(grid.min_y() + grid.resolution() * grid.height())) {
    return absl::InvalidArgumentError("grid extent (origin + resolution x size) must be finite");
  }
  GridSpec out;
  out.min_x = grid.min_x();
  out.min_y = grid.min_y();
  out.resolution = grid.resolution();
  out.width = static_cast<int>(grid.width());
  out.height = static_cast<int>(grid.height());
  return out;
}

void ToProto(const MapHyperparameters& hyperparameters, const std::vector<std::string>& names,
             v1::Hyperparameters* out) {
  out->Clear();
  for (size_t i = 0; i < names.size() && static_cast<Eigen::Index>(i) < hyperparameters.gp.size();
       ++i) {
    (*out->mutable_gp())[names[i]] = hyperparameters.gp[static_cast<Eigen::Index>(i)];
  }
  out->set_alpha(hyperparameters.calibration.alpha);
  out->set_beta(hyperparameters.calibration.beta);
  if (hyperparameters.evidence_weight.has_value())
    out->set_evidence_weight(*hyperparameters.evidence_weight);
}

absl::StatusOr<MapHyperparameters> FromProto(const v1::Hyperparameters& hyperparameters,
                                             const std::vector<std::string>& names) {
  MapHyperparameters out;
  out.gp.resize(static_cast<Eigen::Index>(names.size()));
  for (size_t i = 0; i < names.size(); ++i) {
    auto it = hyperparameters.gp().find(names[i]);
    if (it == hyperparameters.gp().end()) {
      return absl::InvalidArgumentError("hyperparameter " + names[i] + " is missing");
    }
    out.gp[static_cast<Eigen::Index>(i)] = it->second;
  }
  for (const auto& [name, value] : hyperparameters.gp()) {
    if (std::find(names.begin(), names.end(), name) == names.end()) {
      return absl::InvalidArgumentError("unknown hyperparameter " + name);
    }
  }
  out.calibration = {hyperparameters.alpha(), hyperparameters.beta()};
  if (hyperparameters.has_evidence_weight())
    out.evidence_weight = hyperparameters.evidence_weight();
  return out;
}

}  // namespace gpmap::server
