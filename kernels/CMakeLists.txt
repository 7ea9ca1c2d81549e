# Descriptor inference. Depends on nothing of ours.
add_library(segmap_kernels STATIC
  src/cpu_features.cpp
)
target_include_directories(segmap_kernels PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
