// jemalloc's options for gpmap's long-running programs (gpmapd, gpmap-replay, the fleet
// benchmark that stands for gpmapd), compiled into each of them when they are linked with
// jemalloc (the gpmap::allocator target in the top-level CMakeLists.txt; Debian's
// libjemalloc-dev).
//
// Why: a map's factors are n x n matrices of many sizes, freed and allocated again as submaps
// grow, are evicted under the memory budget and are rebuilt, from TBB's and gRPC's threads.
// glibc's malloc keeps what they free in per-thread arenas and cannot return the holes between
// live blocks, so its resident set ran 120 MB above what was in use on the FR079 log. jemalloc
// with one arena reuses those pages across threads: measured in tests/bench/README.md ("Which
// allocator"). The environment's MALLOC_CONF, read after this string, overrides it.
//
// Nothing here is called; jemalloc reads the symbol when it starts. Thread-safety: a constant.
extern "C" {
extern const char* malloc_conf;
const char* malloc_conf = "narenas:1";
}
