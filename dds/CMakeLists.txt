# segmapd's DDS transport (docs/fleet.md): the wire types from
# segmap_wire.idl by Cyclone DDS's idlc (Debian cyclonedds-dev), the codec
# between them and the pipeline's batches, and the endpoints.
enable_language(C)
find_package(CycloneDDS REQUIRED)
idlc_generate(TARGET segmap_wire_types FILES segmap_wire.idl DEFAULT_EXTENSIBILITY final)
add_library(segmap_dds STATIC wire.cpp transport.cpp samples.cpp)
# The generated C source is compiled here once; users get its header.
target_link_libraries(segmap_dds PUBLIC segmap_core CycloneDDS::ddsc PRIVATE segmap_wire_types)
target_include_directories(segmap_dds PUBLIC ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR})
