# segmapd: the real-time multi-robot daemon (docs/daemon.md).
find_package(PkgConfig REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
find_package(spdlog REQUIRED)

# The live input's wire format, shared with `segmap send`.
add_library(segmap_frame STATIC frame.cpp)
target_link_libraries(segmap_frame PUBLIC segmap_core)

add_library(segmap_daemon STATIC outbox.cpp snapshots.cpp socket_input.cpp daemon.cpp robot_thread.cpp localization_thread.cpp writer_thread.cpp
            fleet_thread.cpp)
target_link_libraries(segmap_daemon PUBLIC segmap_frame segmap_dds segmap_core spdlog::spdlog Threads::Threads)
# GCC's ThreadSanitizer build: the queues' fences told to TSan (tests/sanitizers/moodycamel_tsan.hpp).
if(SEGMAP_SANITIZE MATCHES "thread" AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(segmap_daemon PUBLIC -include ${PROJECT_SOURCE_DIR}/tests/sanitizers/moodycamel_tsan.hpp)
endif()

add_executable(segmapd segmapd.cpp)
target_link_libraries(segmapd PRIVATE segmap_daemon PkgConfig::SYSTEMD CLI11::CLI11)
