# Peers: other implementations run against ours in tests. Simbody's elastic
# foundation contact (Debian libsimbody-dev) for the contact element, issue 5
# acceptance 4. The test skips (77) when the peer could not be built.
find_package(Simbody CONFIG QUIET)
if(Simbody_FOUND)
  add_executable(peer-simbody-contact simbody_contact.cpp)
  target_link_libraries(peer-simbody-contact PRIVATE saddle_pipeline ${Simbody_LIBRARIES})
  target_include_directories(peer-simbody-contact SYSTEM PRIVATE ${Simbody_INCLUDE_DIR})
  set_target_properties(peer-simbody-contact PROPERTIES CXX_STANDARD 17)
endif()
add_test(NAME test_contact_simbody COMMAND ${SADDLE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_contact_simbody.py)
set_tests_properties(test_contact_simbody PROPERTIES ENVIRONMENT "${test_env}" SKIP_RETURN_CODE 77 TIMEOUT 900)
