# The world generator and LiDAR ray caster: a library for the CLI and the tests.
add_library(segmap_sim STATIC
  sim/lidar.cpp
  sim/raycast.cpp
  sim/route.cpp
  sim/sensor.cpp
  sim/simulate.cpp
  sim/street.cpp
  sim/world.cpp
)
target_link_libraries(segmap_sim PUBLIC segmap_core Threads::Threads PRIVATE tomlplusplus::tomlplusplus)

# Training data: observation sequences with ground-truth objects, augmentation.
add_library(segmap_dataset STATIC
  dataset/augment.cpp
  dataset/dataset.cpp
  dataset/unlabelled.cpp
)
target_link_libraries(segmap_dataset PUBLIC segmap_core)

# The paper's evaluation (retrieval, reconstruction, semantics, ranks).
add_library(segmap_eval STATIC eval/compare.cpp eval/eval.cpp eval/real.cpp)
target_link_libraries(segmap_eval PUBLIC segmap_dataset)

add_executable(segmap
  segmap/main.cpp
  segmap/cli.cpp
  segmap/cmd_segment.cpp
  segmap/cmd_sim.cpp
  segmap/cmd_model.cpp
  segmap/cmd_replay.cpp
  segmap/cmd_dataset.cpp
  segmap/cmd_train.cpp
  segmap/cmd_eval.cpp
  segmap/cmd_eval_real.cpp
  segmap/cmd_compare.cpp
  segmap/cmd_config.cpp
  segmap/cmd_reconstruct.cpp
  segmap/cmd_send.cpp
  segmap/cmd_batches.cpp
)
target_link_libraries(segmap PRIVATE segmap_core segmap_sim segmap_dataset segmap_eval segmap_frame CLI11::CLI11)

# The trainer (libtorch) is optional: its own executable, so that the product's
# binaries never load libtorch; 'segmap train' runs it from beside itself.
if(SEGMAP_HAVE_TORCH)
  add_library(segmap_train STATIC
    train/decoder.cpp
    train/export.cpp
    train/net.cpp
    train/trainer.cpp
  )
  target_link_libraries(segmap_train PUBLIC segmap_dataset ${TORCH_LIBRARIES})
  add_executable(segmap-train train/main.cpp segmap/cli.cpp)
  target_link_libraries(segmap-train PRIVATE segmap_train CLI11::CLI11)
endif()
