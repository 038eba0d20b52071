#include "gpmap/map/map_options.h"

#include <cmath>

#include "evidence_layer.h"

namespace gpmap {
namespace {

bool Finite(double v) { return std::isfinite(v); }

}  // namespace

absl::Status EvidenceOptions::Validate() const {
  if (!(resolution >= 0.01 && resolution <= 10.0))
    return absl::InvalidArgumentError("evidence.resolution must be in [0.01, 10] metres");
  // At most (2 * 20 + 1)^2 cells per point: bounded work per scan.
  if (!(length > 0.0 && length <= 20.0 * resolution))
    return absl::InvalidArgumentError("evidence.length must be in (0, 20 resolution]");
  if (!(free_spacing >= 0.01 && free_spacing <= 100.0))
    return absl::InvalidArgumentError("evidence.free_spacing must be in [0.01, 100] metres");
  if (!(downsample >= 0.0 && downsample <= 10.0))
    return absl::InvalidArgumentError("evidence.downsample must be in [0, 10] metres");
  if (!(prior > 0.0 && prior <= 1e6))
    return absl::InvalidArgumentError("evidence.prior must be in (0, 1e6]");
  if (!(weight >= 0.0 && weight <= 1.0))
    return absl::InvalidArgumentError("evidence.weight must be in [0, 1]");
  if (max_bytes < 0) return absl::InvalidArgumentError("evidence.max_bytes must be >= 0");
  return absl::OkStatus();
}

absl::Status HeldOutCalibrationOptions::Validate() const {
  if (beam_stride < 1)
    return absl::InvalidArgumentError("held_out_calibration.beam_stride must be >= 1");
  if (capacity < 2 || capacity > 10'000'000) {
    return absl::InvalidArgumentError("held_out_calibration.capacity must be in [2, 10000000]");
  }
  if (refit_every_scans < 1) {
    return absl::InvalidArgumentError("held_out_calibration.refit_every_scans must be >= 1");
  }
  if (min_per_label < 1 || min_per_label > capacity / 2) {  // 2 * min_per_label may overflow
    return absl::InvalidArgumentError(
        "held_out_calibration.min_per_label must be in [1, capacity / 2]");
  }
  if (!(max_alpha > 0.0) || !Finite(max_alpha)) {
    return absl::InvalidArgumentError("held_out_calibration.max_alpha must be positive and finite");
  }
  return absl::OkStatus();
}

absl::Status OccupancyMapOptions::Validate() const {
  if (absl::Status status = sensor.Validate(); !status.ok()) return status;
  if (absl::Status status = held_out_calibration.Validate(); !status.ok()) return status;
  if (absl::Status status = evidence.Validate(); !status.ok()) return status;
  if (absl::Status status = classes.Validate(); !status.ok()) return status;
  if (absl::Status status = submap.Validate(); !status.ok()) return status;
  if (!(noise_variance > 0.0) || !Finite(noise_variance)) {
    return absl::InvalidArgumentError("noise_variance must be positive and finite");
  }
  if (!(calibration.alpha > 0.0) || !Finite(calibration.alpha) || !Finite(calibration.beta)) {
    return absl::InvalidArgumentError("calibration alpha must be positive, beta finite");
  }
  if (!(tile_size > 0.0) || !Finite(tile_size)) {
    return absl::InvalidArgumentError("tile_size must be positive and finite");
  }
  if (max_split_depth < 0 || max_split_depth > 10) {
    return absl::InvalidArgumentError("max_split_depth must be in [0, 10]");
  }
  if (!(committee_margin >= 0.0) || committee_margin > 0.5 * tile_size) {
    return absl::InvalidArgumentError("committee_margin must be in [0, tile_size / 2]");
  }
  if (!(free_point_spacing > 0.0) || !Finite(free_point_spacing)) {
    return absl::InvalidArgumentError("free_point_spacing must be positive and finite");
  }
  if (!(max_segment_length > 0.0) || !Finite(max_segment_length)) {
    return absl::InvalidArgumentError("max_segment_length must be positive and finite");
  }
  if (!(max_extent > 0.0) || !Finite(max_extent)) {
    return absl::InvalidArgumentError("max_extent must be positive and finite");
  }
  // Tile indices are ints at every level: the extent (and the beams beyond it) must fit.
  if ((max_extent + sensor.max_range) / std::ldexp(tile_size, -max_split_depth) > 1e9) {
    return absl::InvalidArgumentError(
        "max_extent is too large for tile_size and max_split_depth "
        "(more than 1e9 tiles across at the deepest level)");
  }
  // The evidence layer's cells too (3.4e10 across), with a cell to spare for interpolation.
  if (evidence.enabled &&
      (max_extent + sensor.max_range + evidence.length) / evidence.resolution + 1.0 >=
          map_internal::EvidenceLayer::kMaxCell) {
    return absl::InvalidArgumentError(
        "max_extent is too large for evidence.resolution (more than 3.4e10 cells across)");
  }
  if (max_beams_per_scan < 1) return absl::InvalidArgumentError("max_beams_per_scan must be >= 1");
  if (max_candidates_per_scan < 1) {
    return absl::InvalidArgumentError("max_candidates_per_scan must be >= 1");
  }
  if (memory_budget < 0) return absl::InvalidArgumentError("memory_budget must be >= 0");
  if (training_reservoir_scans < 0) {
    return absl::InvalidArgumentError("training_reservoir_scans must be >= 0");
  }
  if (max_full_fusion_points < 1) {
    return absl::InvalidArgumentError("max_full_fusion_points must be >= 1");
  }
  if (!(free_threshold >= 0.0 && free_threshold < occupied_threshold &&
        occupied_threshold <= 1.0)) {
    return absl::InvalidArgumentError("thresholds must satisfy 0 <= free < occupied <= 1");
  }
  if (!(quadrature.nodes_per_length_scale > 0.0) || quadrature.nodes_per_length_scale > 1000.0) {
    return absl::InvalidArgumentError("quadrature.nodes_per_length_scale must be in (0, 1000]");
  }
  if (quadrature.min_order < 1 || quadrature.min_order > quadrature.max_order ||
      quadrature.max_order > 4096) {
    return absl::InvalidArgumentError(
        "quadrature orders must satisfy 1 <= min_order <= max_order <= 4096");
  }
  if (non_stationary.enabled) {
    if (absl::Status status = non_stationary.Validate(); !status.ok()) return status;
    if (free_space != FreeSpaceModel::kPoints) {
      return absl::InvalidArgumentError(
          "non_stationary needs free_space: points (the integral kernels "
          "of line observations are stationary only)");
    }
    if (fusion == FusionKind::kFull) {
      return absl::InvalidArgumentError(
          "non_stationary needs slim or robust fusion (the full BCM "
          "assumes one prior for all submaps)");
    }
  }
  return absl::OkStatus();
}

const char* FreeSpaceModelName(FreeSpaceModel model) {
  return EnumNameOf<FreeSpaceModel>(kFreeSpaceModelNames, model);
}

absl::StatusOr<FreeSpaceModel> ParseFreeSpaceModel(std::string_view name) {
  return ParseEnumName<FreeSpaceModel>(kFreeSpaceModelNames, "free space model", name);
}

absl::Status TrainingOptions::Validate() const {
  if (sample_size < 2) return absl::InvalidArgumentError("sample_size must be >= 2");
  if (max_per_submap < 2) return absl::InvalidArgumentError("max_per_submap must be >= 2");
  if (!(max_alpha > 1e-3) || !Finite(max_alpha)) {
    return absl::InvalidArgumentError("max_alpha must be finite and above 1e-3");
  }
  if (!(min_noise_variance > 0.0) || !(min_noise_variance < 1.0)) {
    return absl::InvalidArgumentError("min_noise_variance must be in (0, 1)");
  }
  if (!(log_range > 0.0) || !Finite(log_range)) {
    return absl::InvalidArgumentError("log_range must be positive and finite");
  }
  if (!learn_kernel && !learn_calibration && !learn_classes && !learn_length_scales) {
    return absl::InvalidArgumentError(
        "nothing to learn: enable learn_kernel, learn_calibration, learn_classes or "
        "learn_length_scales");
  }
  if (class_sample < 2) return absl::InvalidArgumentError("class_sample must be >= 2");
  return absl::OkStatus();
}

}  // namespace gpmap
