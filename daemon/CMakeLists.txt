# The daemon's parts (segmapd itself lands with issue #7): the live input's frame format.
add_library(segmap_daemon STATIC frame.cpp)
target_link_libraries(segmap_daemon PUBLIC segmap_core)
