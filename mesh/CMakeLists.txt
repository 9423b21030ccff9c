# Surfaces (SPEC §3): smoothing, marching cubes, correction, Laplacian, dilation, crop, quality.
saddle_folder(saddle_mesh DEPS saddle_pipeline saddle_suitesparse PNG::PNG)

# The Marching Cubes 33 case tables (Lewiner et al. 2003) are not kept in the
# tree: they are generated at build time from Debian's scikit-image, which
# ships them (scripts/gen-mc33-tables).
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/mc33_tables.c ${CMAKE_CURRENT_BINARY_DIR}/mc33_tables.h
  COMMAND ${SADDLE_PYTHON} ${CMAKE_SOURCE_DIR}/scripts/gen-mc33-tables ${CMAKE_CURRENT_BINARY_DIR}
  DEPENDS ${CMAKE_SOURCE_DIR}/scripts/gen-mc33-tables
  COMMENT "Generating the marching cubes case tables from scikit-image")
target_sources(saddle_mesh PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/mc33_tables.c)
target_include_directories(saddle_mesh PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
