find_package(GTest REQUIRED)
find_package(nlohmann_json 3 REQUIRED)  # the tests read the tools' JSON
include(GoogleTest)

# The run's render cache (tests/sim_dataset.hpp): simulated worlds that
# several tests use are rendered once per ctest run, in this folder, which
# the test_worlds fixture empties before the first test and after the last.
set(SEGMAP_TEST_WORLDS ${CMAKE_CURRENT_BINARY_DIR}/test-worlds)
add_test(NAME test_worlds_reset COMMAND ${CMAKE_COMMAND} -E rm -rf ${SEGMAP_TEST_WORLDS})
add_test(NAME test_worlds_remove COMMAND ${CMAKE_COMMAND} -E rm -rf ${SEGMAP_TEST_WORLDS})
set_tests_properties(test_worlds_reset PROPERTIES FIXTURES_SETUP test_worlds)
set_tests_properties(test_worlds_remove PROPERTIES FIXTURES_CLEANUP test_worlds)

# Tests on real data read it from ../shared (never copied here) and skip with a
# visible reason when it is absent. Each test has 600 s; LONG names (a gtest
# filter) the executable's tests that take minutes: they get 1200 s and start
# first (ctest's COST), so that they do not end the run alone on one core.
# OUTSIDE names tests built into the executable but left out of ctest: the
# paper's full-scale runs, too long for every test run on 2 cores.
# Sanitized builds (scripts/run-sanitizers) run 2-15x slower: four times the limits.
set(SEGMAP_TEST_TIMEOUT 600)
set(SEGMAP_LONG_TEST_TIMEOUT 1200)
if(SEGMAP_SANITIZE)
  set(SEGMAP_TEST_TIMEOUT 2400)
  set(SEGMAP_LONG_TEST_TIMEOUT 4800)
endif()
function(segmap_test name)
  cmake_parse_arguments(arg "" "LONG;OUTSIDE" "" ${ARGN})
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE segmap_core GTest::gmock GTest::gtest GTest::gtest_main nlohmann_json::nlohmann_json)
  target_compile_definitions(${name} PRIVATE SEGMAP_SHARED_DIR="${SEGMAP_SHARED_DIR}" SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  set(common FIXTURES_REQUIRED test_worlds ENVIRONMENT SEGMAP_TEST_WORLDS=${SEGMAP_TEST_WORLDS})
  # The executable's other tests: all but the LONG and the OUTSIDE ones.
  set(excluded ${arg_LONG} ${arg_OUTSIDE})
  list(JOIN excluded ":" excluded)
  if(arg_LONG)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "${arg_LONG}"
                         PROPERTIES TIMEOUT ${SEGMAP_LONG_TEST_TIMEOUT} COST 10000 ${common})
  endif()
  if(excluded)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${excluded}" PROPERTIES TIMEOUT ${SEGMAP_TEST_TIMEOUT} ${common})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${SEGMAP_TEST_TIMEOUT} ${common})
  endif()
endfunction()

segmap_test(test_io)
segmap_test(test_json)
segmap_test(test_config)
segmap_test(test_config_schema)
segmap_test(test_voxel_grid)
segmap_test(test_segmenter)
segmap_test(test_description)
segmap_test(test_segment_history)
segmap_test(test_frontend_real)
segmap_test(test_sim)
segmap_test(test_kernels)
segmap_test(test_recognition)
segmap_test(test_pose_graph)
segmap_test(test_target_map)
segmap_test(test_refine)
segmap_test(test_map_file)
segmap_test(test_localizer)
# Five robots on the KITTI 00 route's revisits: minutes on 2 cores. The whole
# route split five ways (13 CPU-minutes here) is run by hand (test_replay.cpp).
segmap_test(test_replay LONG "Replay.FiveRobotsOnTheKittiRevisitsAreLinked"
            OUTSIDE "Replay.KittiRouteSplitIntoFiveRobotsIsLinkedAndCorrected")
target_link_libraries(test_replay PRIVATE segmap_sim)
target_link_libraries(test_sim PRIVATE segmap_sim)
segmap_test(test_sensor)
target_link_libraries(test_sensor PRIVATE segmap_sim)
segmap_test(test_recording)
target_link_libraries(test_recording PRIVATE segmap_sim)
target_link_libraries(test_segment_history PRIVATE segmap_sim)
segmap_test(test_dataset)
target_link_libraries(test_dataset PRIVATE segmap_dataset segmap_sim)
segmap_test(test_odometry)
target_link_libraries(test_odometry PRIVATE segmap_sim)
segmap_test(test_histogram)
segmap_test(test_frame)
target_link_libraries(test_frame PRIVATE segmap_daemon)
segmap_test(test_wire)
target_link_libraries(test_wire PRIVATE segmap_dds)
segmap_test(test_outbox)
target_link_libraries(test_outbox PRIVATE segmap_daemon)
segmap_test(test_envelope)
target_link_libraries(test_envelope PRIVATE segmap_daemon segmap_dataset)
segmap_test(test_schedule)
segmap_test(test_drop_queue)
target_link_libraries(test_drop_queue PRIVATE segmap_daemon)
segmap_test(test_snapshots)
target_link_libraries(test_snapshots PRIVATE segmap_daemon)
segmap_test(test_daemon)
target_link_libraries(test_daemon PRIVATE segmap_daemon segmap_sim)
target_compile_definitions(test_daemon PRIVATE SEGMAP_CLI="$<TARGET_FILE:segmap>" SEGMAPD="$<TARGET_FILE:segmapd>")
add_dependencies(test_daemon segmap segmapd)
segmap_test(test_eval)
target_link_libraries(test_eval PRIVATE segmap_eval)
segmap_test(test_eval_real)
target_link_libraries(test_eval_real PRIVATE segmap_eval)
segmap_test(test_compare)
target_link_libraries(test_compare PRIVATE segmap_eval segmap_sim)
segmap_test(test_model)
target_link_libraries(test_model PRIVATE segmap_eval segmap_sim)
if(SEGMAP_HAVE_TORCH)
  segmap_test(test_train LONG "Train.LearnsAndResumes")
  target_link_libraries(test_train PRIVATE segmap_train segmap_sim)
endif()

add_test(NAME cli_contract COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_contract.sh $<TARGET_FILE:segmap>
         ${PROJECT_SOURCE_DIR} ${SEGMAP_SHARED_DIR})
# Skipped (exit 77) with the reason when ../shared is absent.
add_test(NAME cli_real_data COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_real_data.sh $<TARGET_FILE:segmap>
         ${PROJECT_SOURCE_DIR} ${SEGMAP_SHARED_DIR})
set_tests_properties(cli_real_data PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME daemon_cli COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/daemon_cli.sh $<TARGET_FILE:segmapd> $<TARGET_FILE:segmap>
         ${PROJECT_SOURCE_DIR})
add_test(NAME daemon_disk COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/daemon_disk.sh $<TARGET_FILE:segmapd> $<TARGET_FILE:segmap>)
set_tests_properties(daemon_disk PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME daemon_fleet COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/daemon_fleet.sh $<TARGET_FILE:segmapd> $<TARGET_FILE:segmap>
         ${PROJECT_SOURCE_DIR})
set_tests_properties(daemon_fleet PROPERTIES TIMEOUT ${SEGMAP_TEST_TIMEOUT})
# The fuzz targets live in their own clang build, run by scripts/run-fuzz
# (tests/fuzz_smoke.sh), not here: that second, instrumented build of the core
# is more than a 2-core machine's test run can spare.
if(SEGMAP_BUILD_PERF)
  add_test(NAME perf_frontend_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/perf_smoke.sh $<TARGET_FILE:perf_frontend>
           ${SEGMAP_SHARED_DIR})
  set_tests_properties(perf_frontend_smoke PROPERTIES SKIP_RETURN_CODE 77)
  add_test(NAME perf_server_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/server_smoke.sh $<TARGET_FILE:perf_server>
           $<TARGET_FILE:segmap> $<TARGET_FILE:segmapd>)
  set_tests_properties(perf_server_smoke PROPERTIES TIMEOUT ${SEGMAP_TEST_TIMEOUT})
  add_test(NAME perf_overload_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/overload_smoke.sh $<TARGET_FILE:perf_overload>)
  set_tests_properties(perf_overload_smoke PROPERTIES TIMEOUT ${SEGMAP_TEST_TIMEOUT})
  add_test(NAME perf_reliability_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/reliability_smoke.sh $<TARGET_FILE:perf_crash>
           $<TARGET_FILE:perf_soak> $<TARGET_FILE:segmap> $<TARGET_FILE:perf_fuzz_socket>)
  set_tests_properties(perf_reliability_smoke PROPERTIES TIMEOUT ${SEGMAP_TEST_TIMEOUT})
endif()
