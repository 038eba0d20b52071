# Fuzz targets over the parsers of untrusted input: the CARMEN reader, the YAML config, the
# snapshot loader, and proto conversion + validation (fuzz/README.md).
#
# With GPMAP_FUZZ=ON (clang: -fsanitize=fuzzer, with address and undefined everywhere) each is a
# libFuzzer binary, and ctest runs each for a bounded number of inputs from its seed corpus; a crash, a leak, a timeout or an out-of-memory fails the test and leaves the input in
# fuzz-artifacts/. Without it (the normal build) each target is linked with replay_main.cc and
# ctest feeds it its seed corpus and its regression inputs, the crashes found so far.
# Under ctest each target runs GPMAP_FUZZ_RUNS inputs from a fixed seed, so that a run is
# repeatable (the same inputs here and in CI), and at most GPMAP_FUZZ_SECONDS.
set(GPMAP_FUZZ_RUNS 20000 CACHE STRING "Inputs each fuzz target runs under ctest (GPMAP_FUZZ=ON)")
set(GPMAP_FUZZ_SECONDS 120 CACHE STRING "Seconds each fuzz target may run under ctest at most")
add_custom_target(gpmap_fuzzers)

# gpmap_fuzz_target(NAME RUNS LIBRARIES...): RUNS scales GPMAP_FUZZ_RUNS for targets whose
# inputs are slow (they insert scans into a map), so that every run ends by its count, not by
# the time cap, and replays the same inputs everywhere.
function(gpmap_fuzz_target name runs_percent)
  if(GPMAP_FUZZ)
    add_executable(${name} ${name}.cc)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${name} ${name}.cc replay_main.cc)
  endif()
  target_link_libraries(${name} PRIVATE ${ARGN})
  add_dependencies(gpmap_fuzzers ${name})
  set(corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  # Found crashes, one file each (only once there are any).
  set(regressions "")
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    set(regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endif()
  math(EXPR runs "${GPMAP_FUZZ_RUNS} * ${runs_percent} / 100")
  if(GPMAP_FUZZ)
    # The run's own corpus grows in the build tree; the seeds are read only.
    set(work ${CMAKE_BINARY_DIR}/fuzz-corpus/${name})
    set(artifacts ${CMAKE_BINARY_DIR}/fuzz-artifacts/${name}/)
    add_test(NAME Fuzz.${name}
             COMMAND sh -c "mkdir -p '${work}' '${artifacts}' && exec '$<TARGET_FILE:${name}>' -runs=${runs} -seed=1 -max_total_time=${GPMAP_FUZZ_SECONDS} -timeout=20 -rss_limit_mb=3072 -max_len=65536 -print_final_stats=1 -artifact_prefix='${artifacts}' '${work}' '${corpus}' ${regressions}")
    set_tests_properties(Fuzz.${name} PROPERTIES TIMEOUT 600)
  else()
    add_test(NAME FuzzRegression.${name} COMMAND ${name} ${corpus} ${regressions})
  endif()
endfunction()

gpmap_fuzz_target(carmen_log_fuzzer 5 gpmap::core)
gpmap_fuzz_target(config_fuzzer 100 gpmap::daemon_config)
gpmap_fuzz_target(snapshot_fuzzer 100 gpmap::core ZLIB::ZLIB)
gpmap_fuzz_target(scan_proto_fuzzer 25 gpmap::conversions)
