find_package(GTest REQUIRED)
include(GoogleTest)

# Tests on real data read it from ../shared (never copied here) and skip with a
# visible reason when it is absent. An optional second argument is the
# per-test timeout in seconds (default 600).
function(segmap_test name)
  set(timeout 600)
  if(ARGC GREATER 1)
    set(timeout ${ARGV1})
  endif()
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE segmap_core GTest::gmock GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE SEGMAP_SHARED_DIR="${SEGMAP_SHARED_DIR}" SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${timeout})
endfunction()

segmap_test(test_io)
segmap_test(test_config)
segmap_test(test_voxel_grid)
segmap_test(test_segmenter)
segmap_test(test_description)
segmap_test(test_frontend_real)
segmap_test(test_sim)
segmap_test(test_kernels)
segmap_test(test_recognition)
# Five robots over the whole KITTI 00 route: 210-460 s on 2 cores beside the other tests.
segmap_test(test_replay 1200)
target_link_libraries(test_replay PRIVATE segmap_sim)
target_link_libraries(test_sim PRIVATE segmap_sim)
segmap_test(test_dataset)
target_link_libraries(test_dataset PRIVATE segmap_dataset segmap_sim)
segmap_test(test_odometry)
target_link_libraries(test_odometry PRIVATE segmap_sim)
segmap_test(test_histogram)
segmap_test(test_frame)
target_link_libraries(test_frame PRIVATE segmap_daemon)
segmap_test(test_daemon)
target_link_libraries(test_daemon PRIVATE segmap_daemon segmap_sim)
target_compile_definitions(test_daemon PRIVATE SEGMAP_CLI="$<TARGET_FILE:segmap>" SEGMAPD="$<TARGET_FILE:segmapd>")
add_dependencies(test_daemon segmap segmapd)
segmap_test(test_eval)
target_link_libraries(test_eval PRIVATE segmap_eval)
segmap_test(test_model)
target_link_libraries(test_model PRIVATE segmap_eval segmap_sim)
if(SEGMAP_HAVE_TORCH)
  segmap_test(test_train)
  target_link_libraries(test_train PRIVATE segmap_train segmap_sim)
endif()

add_test(NAME cli_contract COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_contract.sh $<TARGET_FILE:segmap>
         ${PROJECT_SOURCE_DIR} ${SEGMAP_SHARED_DIR})
add_test(NAME daemon_cli COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/daemon_cli.sh $<TARGET_FILE:segmapd> $<TARGET_FILE:segmap>
         ${PROJECT_SOURCE_DIR})
# The fuzz targets live in their own clang build (build-fuzz, scripts/build).
add_test(NAME fuzz_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_smoke.sh ${PROJECT_SOURCE_DIR}/build-fuzz
         ${PROJECT_SOURCE_DIR} ${SEGMAP_SHARED_DIR} $<TARGET_FILE:segmap>)
set_tests_properties(fuzz_smoke PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
if(SEGMAP_BUILD_PERF)
  add_test(NAME perf_frontend_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/perf_smoke.sh $<TARGET_FILE:perf_frontend>
           ${SEGMAP_SHARED_DIR})
endif()
