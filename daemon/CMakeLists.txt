# segmapd: the real-time multi-robot daemon (docs/daemon.md).
find_package(PkgConfig REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
find_package(spdlog REQUIRED)

add_library(segmap_daemon STATIC frame.cpp snapshots.cpp socket_input.cpp daemon.cpp)
target_link_libraries(segmap_daemon PUBLIC segmap_core spdlog::spdlog Threads::Threads)

add_executable(segmapd segmapd.cpp)
target_link_libraries(segmapd PRIVATE segmap_daemon PkgConfig::SYSTEMD)
