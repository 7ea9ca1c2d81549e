# Descriptor inference. Depends only on the file envelope (format/).
add_library(segmap_kernels STATIC
  src/cpu_features.cpp
  src/model.cpp
  src/network.cpp
  src/reference.cpp
  src/standardize.cpp
  src/path_generic.cpp
  src/path_avx2.cpp
  src/path_avxvnni.cpp
  src/path_avx512.cpp
)
target_include_directories(segmap_kernels PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(segmap_kernels PUBLIC segmap_format)
# Only the ISA paths get ISA flags; dispatch picks one at run time (cpuid).
set_source_files_properties(src/path_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
set_source_files_properties(src/path_avxvnni.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma;-mavxvnni")
set_source_files_properties(src/path_avx512.cpp PROPERTIES
  COMPILE_OPTIONS "-mavx2;-mfma;-mavx512f;-mavx512bw;-mavx512vl;-mavx512vnni")
target_compile_options(segmap_kernels PRIVATE -O3)
