# libFuzzer targets for every parser (clang only: scripts/run-fuzz makes them in
# build-fuzz with -DSEGMAP_FUZZ=ON, everything instrumented and under ASan/UBSan).
foreach(target pcd ply kitti config map model frame mcap ros2)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE segmap_frame segmap_core)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
# The sensor description reader lives with the simulator (tools/sim).
add_executable(fuzz_sensor fuzz_sensor.cpp)
target_link_libraries(fuzz_sensor PRIVATE segmap_sensor)
target_link_options(fuzz_sensor PRIVATE -fsanitize=fuzzer)
