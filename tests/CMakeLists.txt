find_package(GTest REQUIRED)
include(GoogleTest)

# Tests on real data read it from ../shared (never copied here) and skip with a
# visible reason when it is absent.
function(segmap_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE segmap_core GTest::gmock GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE SEGMAP_SHARED_DIR="${SEGMAP_SHARED_DIR}" SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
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
segmap_test(test_replay)
target_link_libraries(test_replay PRIVATE segmap_sim)
target_link_libraries(test_sim PRIVATE segmap_sim)
segmap_test(test_dataset)
target_link_libraries(test_dataset PRIVATE segmap_dataset segmap_sim)
if(SEGMAP_HAVE_TORCH)
  segmap_test(test_train)
  target_link_libraries(test_train PRIVATE segmap_train segmap_sim)
endif()

add_test(NAME cli_contract COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_contract.sh $<TARGET_FILE:segmap>
         ${PROJECT_SOURCE_DIR} ${SEGMAP_SHARED_DIR})
if(SEGMAP_BUILD_PERF)
  add_test(NAME perf_frontend_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/perf_smoke.sh $<TARGET_FILE:perf_frontend>
           ${SEGMAP_SHARED_DIR})
endif()
