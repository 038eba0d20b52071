// Map configuration in YAML: the `map:` section of a gpmap config file (gpmap-replay's
// --config and gpmapd's config), mapped onto OccupancyMapOptions. Every key is optional;
// absent keys keep the values of `base`. Unknown keys are errors, so a typo never silently falls
// back to a default. Every option of OccupancyMapOptions has a key; MapConfigReference() lists
// them all with their defaults (`gpmapd --help` prints it), for example
//
//   map:
//     kernel: "matern3(ell=1.1524,sf2=2.3134)+matern3(ell=1.7172,sf2=1.4413)"
//     tile_size: 2
//     fusion: slim                  # one of slim, robust, full
//     sensor:
//       max_range: 100              # metres: longer readings are no-return
//     classes:
//       num_classes: 3              # 0: off; 2..255 (scans' beam_classes 1..N)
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
// Every key of the map: section (without the "map:" line) with the value it has in `values`
// and a comment, each line starting with `indent`; ParseMapConfig() reads it back to `values`.
std::string MapConfigReference(const std::string& indent = "  ",
                               const OccupancyMapOptions& values = {});

}  // namespace gpmap

#endif  // GPMAP_MAP_MAP_CONFIG_H_
