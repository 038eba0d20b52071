// Fuzz target: gpmapd's YAML config (ParseDaemonConfig, which includes the map: section of
// map_config.h). Any text either parses into a config that validates or is refused with a
// status; nothing throws, crashes or hangs.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "daemon_config.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<gpmap::server::DaemonConfig> config = gpmap::server::ParseDaemonConfig(text);
  if (config.ok() && !config->Validate().ok()) __builtin_trap();  // parsed means valid
  return 0;
}
