// Internal to the map module: the one list of OccupancyMapOptions' fields. The YAML reader
// (map_config.cc), the reference config (MapConfigReference) and the snapshot (map_snapshot.cc)
// all walk it, so an option is added in one place: its struct member, its Validate() rule and
// one row here.
//
// Rows are in snapshot order; `since` is the snapshot version that added the field (older
// snapshots leave it at its default). In the config a row is the key `key` of the section
// `section` ("" is map: itself); sections appear in the order of kConfigSections.
//
// Thread-safety: constant data.
#ifndef GPMAP_MAP_MAP_OPTION_TABLE_H_
#define GPMAP_MAP_MAP_OPTION_TABLE_H_

#include <cstdint>
#include <span>
#include <string>
#include <variant>

#include "gpmap/map/occupancy_map.h"

namespace gpmap::map_internal {

struct MapOptionField {
  using Value =
      std::variant<double*, int*, std::int64_t*, bool*, std::string*, FreeSpaceModel*, FusionKind*>;
  const char* section;  // "", "sensor", "classes", "non_stationary", "quadrature"
  const char* key;
  const char* comment;  // for the reference config; "" for none
  int since;            // snapshot version
  Value (*member)(OccupancyMapOptions& options);
};

// Every field, in snapshot order.
std::span<const MapOptionField> MapOptionFields();

// The config's sections in the order the reference lists them, with their comments.
struct MapOptionSection {
  const char* name;
  const char* comment;
};
std::span<const MapOptionSection> MapOptionSections();

}  // namespace gpmap::map_internal

#endif  // GPMAP_MAP_MAP_OPTION_TABLE_H_
