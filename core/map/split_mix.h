// Internal to the map module: splitmix64, a generator specified bit for bit whose whole state
// is one integer, so that what the map draws (the training reservoir's slots, the held-out
// calibration's points) is the same on every platform and after a snapshot is restored.
//
// Thread-safety: a free function of the caller's state.
#ifndef GPMAP_MAP_SPLIT_MIX_H_
#define GPMAP_MAP_SPLIT_MIX_H_

#include <cstdint>

namespace gpmap::map_internal {

// Advances *state and returns the next 64 random bits.
inline std::uint64_t SplitMix64(std::uint64_t* state) {
  std::uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

}  // namespace gpmap::map_internal

#endif  // GPMAP_MAP_SPLIT_MIX_H_
