#include "gpmap/map/map_config.h"

#include <yaml-cpp/yaml.h>

#include <fstream>
#include <set>
#include <sstream>

#include "gpmap/io/yaml_section.h"

namespace gpmap {

absl::StatusOr<OccupancyMapOptions> ParseMapConfig(std::string_view yaml,
                                                   const OccupancyMapOptions& base) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml));
  } catch (const YAML::Exception& error) {
    return absl::InvalidArgumentError(std::string("malformed YAML: ") + error.what());
  }
  OccupancyMapOptions options = base;
  if (!root || root.IsNull()) return options;
  if (!root.IsMap()) return absl::InvalidArgumentError("config must be a YAML mapping");
  const YAML::Node node = root["map"];
  if (!node) return options;
  if (!node.IsMap()) return absl::InvalidArgumentError("map: must be a mapping");
  YamlSection map(node, "map.");
  std::string free_space = FreeSpaceModelName(options.free_space);
  std::string fusion = FusionKindName(options.fusion);
  GPMAP_RETURN_IF_ERROR(map.Read("kernel", &options.kernel));
  GPMAP_RETURN_IF_ERROR(map.Read("noise_variance", &options.noise_variance));
  GPMAP_RETURN_IF_ERROR(map.Read("alpha", &options.calibration.alpha));
  GPMAP_RETURN_IF_ERROR(map.Read("beta", &options.calibration.beta));
  GPMAP_RETURN_IF_ERROR(map.Read("tile_size", &options.tile_size));
  GPMAP_RETURN_IF_ERROR(map.Read("max_split_depth", &options.max_split_depth));
  GPMAP_RETURN_IF_ERROR(map.Read("committee_margin", &options.committee_margin));
  GPMAP_RETURN_IF_ERROR(map.Read("free_space", &free_space));
  GPMAP_RETURN_IF_ERROR(map.Read("free_point_spacing", &options.free_point_spacing));
  GPMAP_RETURN_IF_ERROR(map.Read("max_segment_length", &options.max_segment_length));
  GPMAP_RETURN_IF_ERROR(map.Read("kl_threshold", &options.submap.kl_threshold));
  GPMAP_RETURN_IF_ERROR(map.Read("max_observations", &options.submap.max_observations));
  GPMAP_RETURN_IF_ERROR(map.Read("fusion", &fusion));
  GPMAP_RETURN_IF_ERROR(map.Read("occupied_threshold", &options.occupied_threshold));
  GPMAP_RETURN_IF_ERROR(map.Read("free_threshold", &options.free_threshold));
  GPMAP_RETURN_IF_ERROR(map.Read("training_reservoir_scans", &options.training_reservoir_scans));
  GPMAP_RETURN_IF_ERROR(map.Read("max_extent", &options.max_extent));
  GPMAP_RETURN_IF_ERROR(map.Read("max_beams_per_scan", &options.max_beams_per_scan));
  GPMAP_RETURN_IF_ERROR(map.Read("max_candidates_per_scan", &options.max_candidates_per_scan));
  absl::StatusOr<FreeSpaceModel> free_space_model = ParseFreeSpaceModel(free_space);
  if (!free_space_model.ok()) {
    return absl::InvalidArgumentError("map.free_space: " +
                                      std::string(free_space_model.status().message()));
  }
  options.free_space = *free_space_model;
  absl::StatusOr<FusionKind> fusion_kind = ParseFusionKind(fusion);
  if (!fusion_kind.ok()) {
    return absl::InvalidArgumentError("map.fusion: " + std::string(fusion_kind.status().message()));
  }
  options.fusion = *fusion_kind;
  if (const YAML::Node sensor_node = map.Child("sensor")) {
    if (!sensor_node.IsMap()) return absl::InvalidArgumentError("map.sensor: must be a mapping");
    YamlSection sensor(sensor_node, "map.sensor.");
    GPMAP_RETURN_IF_ERROR(sensor.Read("free_end_margin", &options.sensor.free_end_margin));
    GPMAP_RETURN_IF_ERROR(sensor.Read("usable_range", &options.sensor.usable_range));
    GPMAP_RETURN_IF_ERROR(sensor.Read("max_range", &options.sensor.max_range));
    GPMAP_RETURN_IF_ERROR(sensor.Read("beam_stride", &options.sensor.beam_stride));
    GPMAP_RETURN_IF_ERROR(sensor.Read("min_travel", &options.sensor.min_travel));
    GPMAP_RETURN_IF_ERROR(sensor.CheckUnknown());
  }
  if (const YAML::Node classes_node = map.Child("classes")) {
    if (!classes_node.IsMap()) return absl::InvalidArgumentError("map.classes: must be a mapping");
    YamlSection classes(classes_node, "map.classes.");
    GPMAP_RETURN_IF_ERROR(classes.Read("num_classes", &options.classes.num_classes));
    GPMAP_RETURN_IF_ERROR(classes.Read("kernel", &options.classes.kernel));
    GPMAP_RETURN_IF_ERROR(classes.Read("min_spacing", &options.classes.min_spacing));
    GPMAP_RETURN_IF_ERROR(classes.Read("margin", &options.classes.margin));
    GPMAP_RETURN_IF_ERROR(
        classes.Read("max_points_per_tile", &options.classes.max_points_per_tile));
    GPMAP_RETURN_IF_ERROR(classes.CheckUnknown());
  }
  if (const YAML::Node node = map.Child("non_stationary")) {
    if (!node.IsMap()) return absl::InvalidArgumentError("map.non_stationary: must be a mapping");
    YamlSection section(node, "map.non_stationary.");
    NonStationaryMapOptions& n = options.non_stationary;
    GPMAP_RETURN_IF_ERROR(section.Read("enabled", &n.enabled));
    GPMAP_RETURN_IF_ERROR(section.Read("support_per_side", &n.support_per_side));
    GPMAP_RETURN_IF_ERROR(section.Read("prior_variance", &n.prior_variance));
    GPMAP_RETURN_IF_ERROR(section.Read("correlation_length", &n.correlation_length));
    GPMAP_RETURN_IF_ERROR(section.Read("process_noise", &n.process_noise));
    GPMAP_RETURN_IF_ERROR(section.Read("max_log_offset", &n.max_log_offset));
    GPMAP_RETURN_IF_ERROR(section.Read("min_observations", &n.min_observations));
    GPMAP_RETURN_IF_ERROR(section.Read("max_observations", &n.max_observations));
    GPMAP_RETURN_IF_ERROR(section.Read("max_evaluations", &n.max_evaluations));
    GPMAP_RETURN_IF_ERROR(section.CheckUnknown());
  }
  GPMAP_RETURN_IF_ERROR(map.CheckUnknown());
  if (absl::Status status = options.Validate(); !status.ok()) {
    return absl::InvalidArgumentError("map: " + std::string(status.message()));
  }
  return options;
}

absl::StatusOr<OccupancyMapOptions> LoadMapConfig(const std::string& path,
                                                  const OccupancyMapOptions& base) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError("cannot open config " + path);
  std::ostringstream text;
  text << in.rdbuf();
  absl::StatusOr<OccupancyMapOptions> options = ParseMapConfig(text.str(), base);
  if (!options.ok()) {
    return absl::Status(options.status().code(),
                        path + ": " + std::string(options.status().message()));
  }
  return options;
}

}  // namespace gpmap
