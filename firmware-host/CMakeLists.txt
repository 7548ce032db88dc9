# The shared-memory transport (DESIGN.md, "Shared-memory segment"):
#   mt::shm               the writer (C++), used by meshtalkd and the tools
#   meshtalk-client       libmeshtalk-client, the public C reader API (shared library, installed)
#   meshtalk, mt::cli     the device tool (cli/): feed, watch, record, bench shm; mt::cli is
#                         what the lab's tool (sim/lab/, meshtalk-lab) builds on
#   mt::hostcommon        what the tools and the daemon share (common/): audio source and GPIO
#                         chip specs
#   mt::talker_source     the synthetic talker as a source spec (common/), the lab tool's only
#   mt::outputs           the senders of the blendshape weights (outputs/): Live Link Face
#   meshtalkd, mt::daemon the on-device daemon (daemon/) and its systemd unit (systemd/)
# Install rules: cmake/MtInstall.cmake.

add_library(mt_shm STATIC src/shm/writer.cpp)
add_library(mt::shm ALIAS mt_shm)
target_include_directories(mt_shm PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_shm PUBLIC mt::core PRIVATE mt::build_flags)

add_library(meshtalk-client SHARED src/client/client.c)
add_library(Meshtalk::client ALIAS meshtalk-client)
target_include_directories(meshtalk-client PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_definitions(meshtalk-client PRIVATE MT_CLIENT_BUILDING)
# mt_build_flags stays inside the build tree: the exported target must not name it.
target_link_libraries(meshtalk-client PRIVATE $<BUILD_INTERFACE:mt::build_flags>)
set_target_properties(meshtalk-client PROPERTIES
  C_VISIBILITY_PRESET hidden
  VERSION ${PROJECT_VERSION}
  SOVERSION 0
  EXPORT_NAME client
  PUBLIC_HEADER "${CMAKE_CURRENT_SOURCE_DIR}/include/meshtalk/client.h;${CMAKE_CURRENT_SOURCE_DIR}/include/meshtalk/shm_layout.h")

add_subdirectory(common)

# The device tool and what the lab's tool (sim/lab/) builds on: the argument parser, the
# segment reader loop, the dispatcher and the device commands.
add_library(mt_cli STATIC
  cli/args.cpp
  cli/commands.cpp
  cli/frame_stream.cpp
  cli/cmd_watch.cpp
  cli/cmd_record.cpp
  cli/cmd_bench.cpp
  cli/cmd_feed.cpp)
add_library(mt::cli ALIAS mt_cli)
target_include_directories(mt_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cli)
target_link_libraries(mt_cli PUBLIC mt::core
                      PRIVATE mt::shm Meshtalk::client mt::mesh mt::hostcommon mt::sim
                              mt::build_flags)

add_executable(meshtalk cli/main.cpp)
target_link_libraries(meshtalk PRIVATE mt::cli mt::build_flags)

add_subdirectory(outputs)
add_subdirectory(daemon)
