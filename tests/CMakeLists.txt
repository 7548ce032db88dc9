# One gtest binary per area. Labels: unit, sim, integration, slow (STYLE.md §13).
find_package(GTest REQUIRED)
include(GoogleTest)

# Tests compute expectations in mixed arithmetic; -Wconversion there is noise. Linked after
# mt::build_flags so that these come last on the command line.
add_library(mt_test_flags INTERFACE)
target_compile_options(mt_test_flags INTERFACE -Wno-conversion $<$<COMPILE_LANGUAGE:CXX>:-Wno-old-style-cast>)

# mt_add_gtest(NAME SOURCES... LIBS ... LABELS ... [FIXTURES ...] [RUN_SERIAL])
# RUN_SERIAL: for tests that pace themselves in real time, so that ctest -j does not starve them.
# FIXTURES: ctest fixtures the tests need (test_models: the tiny models, tests/runtime/).
function(mt_add_gtest name)
  cmake_parse_arguments(ARG "RUN_SERIAL" "" "SOURCES;LIBS;LABELS;FIXTURES" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gmock GTest::gtest_main
                        mt::build_flags mt_test_flags)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  set(serial FALSE)
  if(ARG_RUN_SERIAL)
    set(serial TRUE)
  endif()
  set(fixtures "")
  if(ARG_FIXTURES)
    set(fixtures FIXTURES_REQUIRED "${ARG_FIXTURES}")
  endif()
  gtest_discover_tests(${name} PROPERTIES LABELS "${ARG_LABELS}" RUN_SERIAL ${serial} ${fixtures}
                       DISCOVERY_TIMEOUT 60 WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
endfunction()

add_subdirectory(core)
add_subdirectory(audio)
add_subdirectory(gpio)
add_subdirectory(shm)
add_subdirectory(mel)
add_subdirectory(facekit)
add_subdirectory(render)
add_subdirectory(talker)
add_subdirectory(runtime)
add_subdirectory(daemon)
