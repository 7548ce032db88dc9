cmake_minimum_required(VERSION 3.25)
project(meshtalk_edge VERSION 0.1.0 LANGUAGES C CXX)

# Layout and dependencies between folders: ../shared/DESIGN.md, "Folders and targets".

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(MT_WERROR "Treat compiler warnings as errors (CI turns this on)" OFF)
set(MT_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined")
option(MT_BUILD_TESTS "Build the test suites" ON)
# The lab: the synthetic world (face model, speech engines, talker, dataset writer, renderer,
# forced alignment) and its tool meshtalk-lab. OFF builds the device part alone: core, hal
# with the simulated back ends, inference, the shm writer and C client, meshtalkd and the
# device tool meshtalk, without espeak-ng, flite, festival, pocketsphinx, libpng or ffmpeg's
# packages (the tests need the lab's world, so they are off too).
option(MT_LAB "Build the lab (synthetic world, meshtalk-lab) and the tests" ON)
if(NOT MT_LAB AND MT_BUILD_TESTS)
  message(STATUS "MT_LAB=OFF: the device part alone, without the tests (MT_BUILD_TESTS off)")
  set(MT_BUILD_TESTS OFF)
endif()
option(MT_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; scripts/fuzz.sh)" OFF)

include(GNUInstallDirs)
include(cmake/MtWarnings.cmake)

find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)

if(MT_FUZZ)
  # Every library of this build gets libFuzzer's coverage and the sanitizers; the fuzz targets
  # add libFuzzer itself (tests/fuzz/CMakeLists.txt).
  if(NOT CMAKE_C_COMPILER_ID STREQUAL "Clang" OR NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "MT_FUZZ needs clang (CC=clang CXX=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

add_subdirectory(core)
add_subdirectory(hal)
add_subdirectory(sim)
add_subdirectory(inference)
add_subdirectory(firmware-host)
if(MT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MT_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

include(cmake/MtInstall.cmake)
include(cmake/MtPackage.cmake)
