# One gtest binary per area. Labels: unit, sim, integration, slow (STYLE.md §13).
find_package(GTest REQUIRED)
include(GoogleTest)

# Tests compute expectations in mixed arithmetic; -Wconversion there is noise. Linked after
# mt::build_flags so that these come last on the command line.
add_library(mt_test_flags INTERFACE)
target_compile_options(mt_test_flags INTERFACE -Wno-conversion $<$<COMPILE_LANGUAGE:CXX>:-Wno-old-style-cast>)

# mt_add_gtest(NAME SOURCES... LIBS ... LABELS ... [FIXTURES ...] [RUN_SERIAL] [TORCH])
# RUN_SERIAL: for tests that pace themselves in real time, so that ctest -j does not starve them.
# FIXTURES: ctest fixtures the tests need (test_models: the tiny models, tests/runtime/).
# LIBS with mt::torchscript: the tests load TorchScript files in this process too
# (tests/support/enable_torchscript.cpp turns it on before main).
# TORCH: the tests run libtorch, in this process or through meshtalk/meshtalkd. Under the
# sanitizers libtorch starts several seconds per process and runs many times slower, so there
# these tests are labelled `slow` (instead of their LABELS): scripts/test.sh's sanitizer pass
# builds and runs the others (target quick_tests), `scripts/test.sh --slow` runs the rest.
set(MT_QUICK_TEST_TARGETS "" CACHE INTERNAL "")
function(mt_add_gtest name)
  cmake_parse_arguments(ARG "RUN_SERIAL;TORCH" "" "SOURCES;LIBS;LABELS;FIXTURES" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gmock GTest::gtest_main
                        mt::build_flags mt_test_flags)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  if("mt::torchscript" IN_LIST ARG_LIBS)
    target_sources(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests/support/enable_torchscript.cpp)
  endif()
  set(serial FALSE)
  if(ARG_RUN_SERIAL)
    set(serial TRUE)
  endif()
  set(fixtures "")
  if(ARG_FIXTURES)
    set(fixtures FIXTURES_REQUIRED "${ARG_FIXTURES}")
  endif()
  # One label only: gtest_discover_tests() splits a list value into separate properties.
  set(labels ${ARG_LABELS})
  if(ARG_TORCH AND MT_SANITIZE)
    set(labels slow)
  endif()
  if(NOT ARG_TORCH)
    set(MT_QUICK_TEST_TARGETS ${MT_QUICK_TEST_TARGETS} ${name} CACHE INTERNAL "")
  endif()
  gtest_discover_tests(${name} PROPERTIES LABELS "${labels}" RUN_SERIAL ${serial} ${fixtures}
                       DISCOVERY_TIMEOUT 60 WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
endfunction()

# mt_slow_when_sanitized(TEST...): add_test() tests that need the whole build (install checks)
# or libtorch: `slow` under the sanitizers, like TORCH above.
function(mt_slow_when_sanitized)
  if(MT_SANITIZE)
    foreach(t ${ARGN})
      get_test_property(${t} LABELS labels)
      if(NOT labels)
        set(labels "")
      endif()
      list(APPEND labels slow)
      set_tests_properties(${t} PROPERTIES LABELS "${labels}")
    endforeach()
  endif()
endfunction()

add_subdirectory(core)
add_subdirectory(audio)
add_subdirectory(gpio)
add_subdirectory(shm)
add_subdirectory(outputs)
add_subdirectory(mel)
add_subdirectory(facekit)
add_subdirectory(render)
add_subdirectory(talker)
add_subdirectory(runtime)
add_subdirectory(daemon)

# Every test binary that runs no libtorch: what the sanitizer pass of scripts/test.sh builds.
add_custom_target(quick_tests DEPENDS ${MT_QUICK_TEST_TARGETS})
