# The shared-memory transport (DESIGN.md, "Shared-memory segment"):
#   mt::shm               the writer (C++), used by meshtalkd and the tools
#   meshtalk-client       libmeshtalk-client, the public C reader API (shared library, installed)
#   meshtalk              the command-line tool (cli/): watch, record, bench, ...
#   mt::hostcommon        what the tool and the daemon share (common/): audio source and GPIO
#                         chip specs
#   mt::talker_source     the synthetic talker as a source spec (common/), the tool's only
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

find_package(OpenMesh REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
add_executable(meshtalk
  cli/main.cpp
  cli/args.cpp
  cli/frame_stream.cpp
  cli/cmd_watch.cpp
  cli/cmd_record.cpp
  cli/cmd_bench.cpp
  cli/cmd_feed.cpp
  cli/cmd_render.cpp
  cli/cmd_facekit.cpp
  cli/cmd_dataset.cpp
  cli/model_io.cpp
  cli/cmd_animate.cpp
  cli/mouth_plot.cpp
  cli/cmd_eval.cpp
  cli/cmd_eval_real.cpp
  cli/cmd_bench_model.cpp)
target_link_libraries(meshtalk PRIVATE mt::shm Meshtalk::client mt::core OpenMeshCore
                      mt::sim mt::hal_alsa mt::facekit mt::render mt::talker
                      mt::runtime mt::metrics mt::mel nlohmann_json::nlohmann_json
                      mt::hostcommon mt::talker_source mt::align mt::build_flags)
set_target_properties(meshtalk PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
# GCC 12 with -fsanitize reports a false -Wmaybe-uninitialized inside OpenMesh's property
# vectors (std::construct_at of VectorT); it is not in our code.
set_source_files_properties(cli/cmd_record.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)

# The template the shipped models in models/ animate, written from the face model by the lab
# command beside them (meshtalkd's default: template.ply in the model's folder), with the face
# model's license. Generated, never committed (git-ignored): it is ICT FaceKit's data.
set(MT_FACEKIT_DIR ${PROJECT_SOURCE_DIR}/../shared/facekit)
if(EXISTS ${MT_FACEKIT_DIR}/manifest.json)
  add_custom_command(
    OUTPUT ${PROJECT_SOURCE_DIR}/models/template.ply ${PROJECT_SOURCE_DIR}/models/LICENSE.facekit
    COMMAND meshtalk facekit template --facekit ${MT_FACEKIT_DIR}
            --out ${PROJECT_SOURCE_DIR}/models/template.ply
    DEPENDS meshtalk ${MT_FACEKIT_DIR}/neutral.obj ${MT_FACEKIT_DIR}/manifest.json
    COMMENT "Writing models/template.ply from the face model"
    VERBATIM)
  add_custom_target(default_template ALL
    DEPENDS ${PROJECT_SOURCE_DIR}/models/template.ply)
else()
  message(STATUS "No face model at ${MT_FACEKIT_DIR}: models/template.ply is not written "
                 "(meshtalkd then needs --template)")
endif()

add_subdirectory(daemon)
