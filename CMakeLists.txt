cmake_minimum_required(VERSION 3.20)
project(segmap VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# (The fuzzing build, SEGMAP_FUZZ below, sets its own optimisation flags.)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES AND NOT SEGMAP_FUZZ)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SEGMAP_WERROR "Treat warnings as errors (CI)" OFF)
option(SEGMAP_BUILD_TESTS "Build the tests" ON)
option(SEGMAP_BUILD_PERF "Build the benchmarks" ON)
# Where the shared KITTI-derived data lives (never copied into the repository).
set(SEGMAP_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH "Folder holding data/ and docs/")

# The whole project builds for baseline x86-64; only kernel translation units
# get ISA flags (kernels/CMakeLists.txt), picked at run time.
add_compile_options(-Wall -Wextra)
# GCC 12 reports std::string concatenation as overlapping memcpy (GCC PR 105651).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  add_compile_options(-Wno-restrict)
endif()
if(SEGMAP_WERROR)
  add_compile_options(-Werror)
endif()

# Sanitizer builds (scripts/run-sanitizers): "thread", or "address,undefined".
# The trainer is left out of them (libtorch is not instrumented).
set(SEGMAP_SANITIZE "" CACHE STRING "Build with -fsanitize=VALUE (thread | address,undefined)")
if(SEGMAP_SANITIZE)
  add_compile_options(-fsanitize=${SEGMAP_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all -g)
  add_link_options(-fsanitize=${SEGMAP_SANITIZE})
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 CONFIG REQUIRED)  # command lines (core/common/command_line.hpp)
find_package(Threads REQUIRED)
# libtorch (Debian's libtorch-dev, or a CUDA build through CMAKE_PREFIX_PATH)
# only for the optional trainer: scripts/install-deps --train.
option(SEGMAP_BUILD_TRAINER "Build the trainer when libtorch is found" ON)
set(SEGMAP_HAVE_TORCH OFF)
if(SEGMAP_BUILD_TRAINER)
  find_package(Torch QUIET)
  if(Torch_FOUND)
    set(SEGMAP_HAVE_TORCH ON)
    message(STATUS "segmap: libtorch ${Torch_VERSION} found, building the trainer")
  else()
    message(STATUS "segmap: libtorch not found, no trainer (scripts/install-deps --train)")
  endif()
endif()

# Fuzzing build (clang; scripts/run-fuzz makes it in build-fuzz when clang++ is
# there): every parser's code instrumented, under ASan and UBSan, and only the
# libFuzzer targets (tests/fuzz) built.
option(SEGMAP_FUZZ "Build only the libFuzzer targets (clang)" OFF)
if(SEGMAP_FUZZ)
  # -O1 and line tables, as libFuzzer's documentation suggests (quicker to
  # build than -O2 -g, and the reports still name file and line).
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer
                      -O1 -gline-tables-only)
  add_link_options(-fsanitize=address,undefined)
  add_subdirectory(format)
  add_subdirectory(kernels)
  add_subdirectory(core)
  add_library(segmap_frame STATIC daemon/frame.cpp)
  target_link_libraries(segmap_frame PUBLIC segmap_core)
  add_library(segmap_sensor STATIC tools/sim/sensor.cpp tools/sim/lidar.cpp tools/sim/raycast.cpp tools/sim/world.cpp tools/sim/street.cpp
              tools/sim/route.cpp)
  target_link_libraries(segmap_sensor PUBLIC segmap_core PRIVATE tomlplusplus::tomlplusplus)
  add_subdirectory(tests/fuzz)
  return()
endif()

add_subdirectory(format)
add_subdirectory(kernels)
add_subdirectory(core)
add_subdirectory(tools)
add_subdirectory(dds)
add_subdirectory(daemon)

if(SEGMAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SEGMAP_BUILD_PERF)
  add_subdirectory(perf)
endif()

# `cmake --install build`: the daemon as a service (systemd/segmapd.service).
include(GNUInstallDirs)
install(TARGETS segmapd segmap RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES systemd/segmapd.service DESTINATION ${CMAKE_INSTALL_PREFIX}/lib/systemd/system)
install(FILES models/segmap64.segmapnn models/MODEL_CARD.md DESTINATION ${CMAKE_INSTALL_DATADIR}/segmap/models)
install(FILES config/segmapd.toml config/kitti.toml config/hdl32e.toml config/vlp16.toml config/os1-64.toml
              config/os1-128.toml DESTINATION ${CMAKE_INSTALL_DATADIR}/segmap/config)
