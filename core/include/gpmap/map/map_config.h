// Map configuration in YAML: the `map:` section of a gpmap config file (gpmap-replay's
// --config and gpmapd's config), mapped onto OccupancyMapOptions. Every key is optional;
// absent keys keep the values of `base`. Unknown keys are errors, so a typo never silently falls
// back to a default.
//
//   map:
//     kernel: "matern3(ell=1.1524,sf2=2.3134)+matern3(ell=1.7172,sf2=1.4413)"
//     noise_variance: 0.01
//     alpha: 566.604            # probit calibration
//     beta: -111.811
//     tile_size: 2.0            # metres, side of a level-0 tile
//     max_split_depth: 3        # a full submap splits in four, at most this many times
//     committee_margin: 0.125   # metres
//     free_space: points        # or segments
//     free_point_spacing: 0.5
//     max_segment_length: 1.0
//     kl_threshold: 0.5         # active sampling; 0 keeps everything
//     max_observations: 300     # per submap
//     fusion: slim              # or robust, full
//     occupied_threshold: 0.7
//     free_threshold: 0.3
//     training_reservoir_scans: 200
//     max_extent: 1000000       # metres: poses within +-max_extent on both axes
//     max_beams_per_scan: 16384
//     max_candidates_per_scan: 100000
//     classes:                # what occupies a point, from labelled beams (class_layer.h)
//       num_classes: 0          # 0: off; 2..255
//       kernel: "matern3(ell=0.5,sf2=1)"
//       min_spacing: 0.1
//       margin: 0.5
//       max_points_per_tile: 200
//     sensor:
//       free_end_margin: 0.1
//       usable_range: 0.0       # 0 drops no-return readings
//       max_range: 100.0        # longer readings are no-return readings
//       beam_stride: 1
//       min_travel: 0.0
//
// Stateless; thread-safe.
#ifndef GPMAP_MAP_MAP_CONFIG_H_
#define GPMAP_MAP_MAP_CONFIG_H_

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "gpmap/map/occupancy_map.h"

namespace gpmap {

// Errors: kInvalidArgument for malformed YAML, unknown keys, values of the wrong type (each
// naming the key), or options that do not validate.
absl::StatusOr<OccupancyMapOptions> ParseMapConfig(std::string_view yaml,
                                                   const OccupancyMapOptions& base = {});
// As ParseMapConfig on the file's contents; kNotFound if it cannot be read.
absl::StatusOr<OccupancyMapOptions> LoadMapConfig(const std::string& path,
                                                  const OccupancyMapOptions& base = {});

}  // namespace gpmap

#endif  // GPMAP_MAP_MAP_CONFIG_H_
