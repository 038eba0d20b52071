include(GoogleTest)

# One executable per module of core/, mirroring core/src.
function(gpmap_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gpmap::core GTest::gtest_main TBB::tbb)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60)
endfunction()

gpmap_test(kernel_test core/kernel_test.cc core/quadrature_test.cc)
gpmap_test(observation_covariance_test core/observation_covariance_test.cc)
gpmap_test(gaussian_process_test core/gaussian_process_test.cc)
gpmap_test(classification_test core/classification_test.cc)
gpmap_test(learning_test core/learning_test.cc)
gpmap_test(committee_test core/committee_test.cc)
gpmap_test(active_sampling_test core/active_sampling_test.cc)
