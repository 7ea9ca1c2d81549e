# The world generator and LiDAR ray caster: a library for the CLI and the tests.
add_library(segmap_sim STATIC
  sim/lidar.cpp
  sim/raycast.cpp
  sim/route.cpp
  sim/simulate.cpp
  sim/world.cpp
)
target_link_libraries(segmap_sim PUBLIC segmap_core Threads::Threads)

add_executable(segmap
  segmap/main.cpp
  segmap/cli.cpp
  segmap/cmd_segment.cpp
  segmap/cmd_sim.cpp
  segmap/cmd_model.cpp
  segmap/cmd_replay.cpp
)
target_link_libraries(segmap PRIVATE segmap_core segmap_sim)
