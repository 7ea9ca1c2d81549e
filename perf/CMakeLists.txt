add_executable(perf_frontend frontend.cpp)
target_link_libraries(perf_frontend PRIVATE segmap_core)
target_compile_definitions(perf_frontend PRIVATE SEGMAP_SHARED_DIR="${SEGMAP_SHARED_DIR}")

add_executable(perf_sim sim.cpp)
target_link_libraries(perf_sim PRIVATE segmap_sim)
