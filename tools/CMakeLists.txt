add_executable(segmap
  segmap/main.cpp
  segmap/cli.cpp
  segmap/cmd_segment.cpp
)
target_link_libraries(segmap PRIVATE segmap_core)
