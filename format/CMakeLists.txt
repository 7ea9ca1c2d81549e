# The envelope every segmap file and wire format shares. Depends on nothing of ours.
add_library(segmap_format STATIC src/envelope.cpp)
target_include_directories(segmap_format PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
