# Every tests/test_*.c is a C test program, every tests/test_*.py a Python
# test run with Debian's python3 (which has numpy, scipy, nibabel,
# scikit-image, VTK). Exit 77 means skipped (e.g. ../shared absent).
set(SADDLE_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH "the read-only shared folder")
set(test_env
  "SADDLE_BIN=${CMAKE_BINARY_DIR}/bin"
  "SADDLE_SOURCE=${CMAKE_SOURCE_DIR}"
  "SADDLE_SHARED=${SADDLE_SHARED_DIR}"
  "SADDLE_TMP=${CMAKE_BINARY_DIR}/test-tmp"
  "PYTHONDONTWRITEBYTECODE=1"
  "PYTHONPATH=${CMAKE_CURRENT_SOURCE_DIR}")
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/test-tmp)

file(GLOB c_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.c)
foreach(src ${c_tests})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE saddle_sim saddle_fit saddle_mesh saddle_segment saddle_pipeline)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "${test_env}" SKIP_RETURN_CODE 77 TIMEOUT 300)
endforeach()

file(GLOB py_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.py)
foreach(src ${py_tests})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME ${name} COMMAND ${SADDLE_PYTHON} ${src})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "${test_env}" SKIP_RETURN_CODE 77 TIMEOUT 600)
endforeach()

file(GLOB sh_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.sh)
foreach(src ${sh_tests})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME ${name} COMMAND bash ${src})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "${test_env}" SKIP_RETURN_CODE 77 TIMEOUT 600)
endforeach()

# Peer programs (C++) and their tests.
add_subdirectory(peers)
