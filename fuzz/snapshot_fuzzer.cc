// Fuzz target: the map snapshot loader (OccupancyMap::DeserializeSnapshot). The input is used
// twice: as a whole file, and — so that mutations reach past the checksum — as a version byte
// and a payload wrapped in a valid header and CRC. A loaded map must serialise and load again.
#include <zlib.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "gpmap/map/occupancy_map.h"

namespace {

std::string Wrap(std::uint32_t version, const std::string& payload) {
  std::string out = "GPMAPSNP";
  const std::uint64_t size = payload.size();
  out.append(reinterpret_cast<const char*>(&version), 4);
  out.append(reinterpret_cast<const char*>(&size), 8);
  out.append(payload);
  const std::uint32_t crc = static_cast<std::uint32_t>(
      crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(payload.data()),
            static_cast<uInt>(payload.size())));
  out.append(reinterpret_cast<const char*>(&crc), 4);
  return out;
}

void Load(const std::string& bytes) {
  absl::StatusOr<std::unique_ptr<gpmap::OccupancyMap>> map =
      gpmap::OccupancyMap::DeserializeSnapshot(bytes);
  if (!map.ok()) return;
  const std::string again = (*map)->SerializeSnapshot();
  if (!gpmap::OccupancyMap::DeserializeSnapshot(again).ok()) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  Load(input);
  // A snapshot file as input: re-wrap its payload; anything else: byte 0 is the version.
  if (size > 24 && std::memcmp(data, "GPMAPSNP", 8) == 0) {
    std::uint32_t version;
    std::memcpy(&version, data + 8, 4);
    Load(Wrap(version, input.substr(20, size - 24)));
  } else if (size > 0) {
    Load(Wrap(1 + data[0] % 4, input.substr(1)));
  }
  return 0;
}
