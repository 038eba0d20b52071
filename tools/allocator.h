// Which allocator this process runs on, for the programs that link gpmap::allocator (gpmapd
// logs it at start, gpmap-replay prints it in its JSON): "jemalloc 5.3.0-0-g..., 1 arena" when
// jemalloc is linked in (tools/jemalloc_options.cc), "glibc malloc" otherwise. Header-only;
// thread-safe (it only reads jemalloc's settings).
#ifndef GPMAP_TOOLS_ALLOCATOR_H_
#define GPMAP_TOOLS_ALLOCATOR_H_

#include <cstddef>
#include <string>

// jemalloc's control interface; null when jemalloc is not linked in.
extern "C" int mallctl(const char* name, void* old_value, std::size_t* old_size, void* new_value,
                       std::size_t new_size) __attribute__((weak));

namespace gpmap::tools {

inline std::string AllocatorDescription() {
  if (mallctl == nullptr) return "glibc malloc";
  const char* version = nullptr;
  std::size_t size = sizeof version;
  unsigned arenas = 0;
  std::size_t arenas_size = sizeof arenas;
  if (mallctl("version", &version, &size, nullptr, 0) != 0 || version == nullptr ||
      mallctl("opt.narenas", &arenas, &arenas_size, nullptr, 0) != 0) {
    return "jemalloc";
  }
  return std::string("jemalloc ") + version + ", " + std::to_string(arenas) +
         (arenas == 1 ? " arena" : " arenas");
}

}  // namespace gpmap::tools

#endif  // GPMAP_TOOLS_ALLOCATOR_H_
