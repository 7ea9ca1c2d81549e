add_executable(perf_frontend frontend.cpp)
target_link_libraries(perf_frontend PRIVATE segmap_core CLI11::CLI11)
target_compile_definitions(perf_frontend PRIVATE SEGMAP_SHARED_DIR="${SEGMAP_SHARED_DIR}")

add_executable(perf_sim sim.cpp)
target_link_libraries(perf_sim PRIVATE segmap_sim CLI11::CLI11)

find_package(benchmark REQUIRED)
add_executable(perf_kernels kernels.cpp peak_avx2.cpp)
set_source_files_properties(peak_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
target_link_libraries(perf_kernels PRIVATE segmap_core benchmark::benchmark)
target_compile_definitions(perf_kernels PRIVATE SEGMAP_SHARED_DIR="${SEGMAP_SHARED_DIR}" SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# oneDNN is a benchmark anchor only (scripts/install-deps --bench installs it).
find_package(dnnl CONFIG QUIET)
if(dnnl_FOUND)
  add_executable(perf_kernels_onednn kernels_onednn.cpp)
  target_link_libraries(perf_kernels_onednn PRIVATE DNNL::dnnl benchmark::benchmark)
else()
  message(STATUS "oneDNN not found: perf_kernels_onednn (the benchmark anchor) is not built")
endif()

add_executable(perf_knn knn.cpp)
target_link_libraries(perf_knn PRIVATE segmap_core lz4 CLI11::CLI11)

add_executable(perf_icp icp.cpp)
target_link_libraries(perf_icp PRIVATE segmap_core CLI11::CLI11)
target_compile_definitions(perf_icp PRIVATE SEGMAP_SHARED_DIR="${SEGMAP_SHARED_DIR}")

# The daemon's latency suite (docs/performance.md): simulated KITTI 00 robots at 10 Hz.
add_executable(perf_latency latency.cpp)
target_link_libraries(perf_latency PRIVATE segmap_daemon segmap_sim CLI11::CLI11)
target_compile_definitions(perf_latency PRIVATE SEGMAP_SHARED_DIR="${SEGMAP_SHARED_DIR}" SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# A training step, the trainer's network vs the same written with libtorch's
# layers (libtorch only). Not in `all`: one more libtorch compile (~1.5 min)
# that no test needs; `cmake --build build --target perf_train_step`.
if(TARGET segmap_train)
  add_executable(perf_train_step EXCLUDE_FROM_ALL train_step.cpp)
  target_link_libraries(perf_train_step PRIVATE segmap_train CLI11::CLI11)
endif()

add_executable(perf_overload overload.cpp)
target_link_libraries(perf_overload PRIVATE segmap_daemon segmap_sim CLI11::CLI11)
target_compile_definitions(perf_overload PRIVATE SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(perf_crash crash.cpp)
target_link_libraries(perf_crash PRIVATE segmap_core CLI11::CLI11)
target_compile_definitions(perf_crash PRIVATE SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(perf_soak soak.cpp)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(perf_soak PRIVATE segmap_core segmap_frame nlohmann_json::nlohmann_json CLI11::CLI11)
target_compile_definitions(perf_soak PRIVATE SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(perf_fuzz_socket fuzz_socket.cpp)
target_link_libraries(perf_fuzz_socket PRIVATE segmap_core segmap_frame nlohmann_json::nlohmann_json CLI11::CLI11)
target_compile_definitions(perf_fuzz_socket PRIVATE SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(perf_wire wire.cpp)
target_link_libraries(perf_wire PRIVATE segmap_dds segmap_frame CLI11::CLI11)
target_compile_definitions(perf_wire PRIVATE SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(perf_server server.cpp)
target_link_libraries(perf_server PRIVATE segmap_dds nlohmann_json::nlohmann_json CLI11::CLI11)
target_compile_definitions(perf_server PRIVATE SEGMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SEGMAP_BINARY_DIR="${PROJECT_BINARY_DIR}")
