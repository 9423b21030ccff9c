# saddle: segmented MRI of the thumb -> simulated CMC (saddle) joint.
cmake_minimum_required(VERSION 3.18)
project(saddle VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)          # only for the CGAL bridge
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O2 -g")
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g")

option(SADDLE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SADDLE_FUZZ "Build libFuzzer targets (needs clang)" OFF)

add_compile_options(-Wall -Wextra)
add_compile_definitions(_POSIX_C_SOURCE=200809L)
if(SADDLE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# --- dependencies (all Debian packages; see scripts/install-deps) ---
find_package(PkgConfig REQUIRED)
pkg_check_modules(JANSSON REQUIRED IMPORTED_TARGET jansson)
pkg_check_modules(ASSIMP REQUIRED IMPORTED_TARGET assimp)
pkg_check_modules(NLOPT REQUIRED IMPORTED_TARGET nlopt)
find_package(SUNDIALS REQUIRED CONFIG)
find_package(CGAL REQUIRED CONFIG)
find_package(ZLIB REQUIRED)
find_package(PNG REQUIRED)

find_path(NIFTI_INCLUDE_DIR nifti2_io.h PATH_SUFFIXES nifti REQUIRED)
find_library(NIFTI2_LIBRARY nifti2 REQUIRED)
find_library(ZNZ_LIBRARY znz REQUIRED)
add_library(saddle_nifti INTERFACE)
target_include_directories(saddle_nifti SYSTEM INTERFACE ${NIFTI_INCLUDE_DIR})
target_link_libraries(saddle_nifti INTERFACE ${NIFTI2_LIBRARY} ${ZNZ_LIBRARY} ZLIB::ZLIB m)

find_path(SUITESPARSE_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
find_library(KLU_LIBRARY klu REQUIRED)
find_library(SUITESPARSECONFIG_LIBRARY suitesparseconfig REQUIRED)
add_library(saddle_suitesparse INTERFACE)
target_include_directories(saddle_suitesparse SYSTEM INTERFACE ${SUITESPARSE_INCLUDE_DIR})
target_link_libraries(saddle_suitesparse INTERFACE ${CHOLMOD_LIBRARY} ${KLU_LIBRARY} ${SUITESPARSECONFIG_LIBRARY})

add_library(saddle_sundials INTERFACE)
target_link_libraries(saddle_sundials INTERFACE
  SUNDIALS::ida_shared SUNDIALS::kinsol_shared SUNDIALS::nvecserial_shared
  SUNDIALS::sunmatrixdense_shared SUNDIALS::sunlinsoldense_shared
  SUNDIALS::sunmatrixsparse_shared SUNDIALS::sunlinsolklu_shared saddle_suitesparse)

set(SADDLE_DATA_DIR "${CMAKE_SOURCE_DIR}/data")
# Debian's python3 (not a pyenv one first on PATH): it has numpy, scikit-image, SciPy, VTK.
find_program(SADDLE_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)

# Every stage's executable goes to build/bin so the pipeline finds them in one place.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

# One folder = one library of that stage's algorithms (every *.c / *.cpp that
# is not a main) plus one thin executable per saddle-<verb>.c in it.
function(saddle_folder lib)      # saddle_folder(saddle_mesh DEPS lib...)
  cmake_parse_arguments(S "" "" "DEPS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.c ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  file(GLOB mains CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/saddle-*.c)
  list(REMOVE_ITEM sources ${mains} "")
  if(sources)
    add_library(${lib} STATIC ${sources})
  else()
    add_library(${lib} INTERFACE)
  endif()
  get_target_property(kind ${lib} TYPE)
  if(kind STREQUAL "INTERFACE_LIBRARY")
    target_include_directories(${lib} INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
    target_link_libraries(${lib} INTERFACE ${S_DEPS})
  else()
    target_include_directories(${lib} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
    target_link_libraries(${lib} PUBLIC ${S_DEPS})
    target_compile_definitions(${lib} PRIVATE SADDLE_VERSION="${PROJECT_VERSION}"
                               SADDLE_DATA_DIR="${SADDLE_DATA_DIR}")
  endif()
  foreach(m ${mains})
    get_filename_component(exe ${m} NAME_WE)
    add_executable(${exe} ${m})
    target_link_libraries(${exe} PRIVATE ${lib})
    target_compile_definitions(${exe} PRIVATE SADDLE_VERSION="${PROJECT_VERSION}")
  endforeach()
endfunction()

add_subdirectory(pipeline)
add_subdirectory(segment)
add_subdirectory(mesh)
add_subdirectory(fit)
add_subdirectory(sim)

# (not include(CTest): a dependency's config leaves BUILD_TESTING=OFF in the cache)
enable_testing()
add_subdirectory(tests)
