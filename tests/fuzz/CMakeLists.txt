# libFuzzer targets, one per parser (issue 21): built only with -DMT_FUZZ=ON and clang, in a
# build folder of their own (scripts/fuzz.sh: build-fuzz/). The top-level CMakeLists.txt
# compiles every project library of that build with -fsanitize=fuzzer-no-link,address,undefined
# so that the coverage reaches into the code under test; each target links only the libraries
# of its parser (no libtorch). Seed corpora: corpus/<name>/.

# mt_add_fuzzer(NAME SOURCES... LIBS ...): the executable fuzz_NAME in build-fuzz/fuzz/.
set(MT_FUZZ_TARGETS "" CACHE INTERNAL "")
function(mt_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(fuzz_${name} ${ARG_SOURCES})
  target_link_libraries(fuzz_${name} PRIVATE ${ARG_LIBS} mt::build_flags)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer -Wno-conversion
                         $<$<COMPILE_LANGUAGE:CXX>:-Wno-old-style-cast>)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(fuzz_${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  set(MT_FUZZ_TARGETS ${MT_FUZZ_TARGETS} fuzz_${name} CACHE INTERNAL "")
endfunction()

find_package(nlohmann_json 3 REQUIRED)

mt_add_fuzzer(meta SOURCES fuzz_meta.cpp LIBS mt::model_meta)
mt_add_fuzzer(config SOURCES fuzz_config.cpp fuzz_util.cpp LIBS mt::daemon_config)
# The strict OBJ reader (mt/mesh/detail/obj_reader.h) and the template reader (mt::mesh).
mt_add_fuzzer(obj SOURCES fuzz_obj.cpp fuzz_util.cpp LIBS mt::mesh)
mt_add_fuzzer(template SOURCES fuzz_template.cpp fuzz_util.cpp LIBS mt::mesh)
mt_add_fuzzer(client SOURCES fuzz_client.cpp LIBS Meshtalk::client)
# audio_spec.cpp with the talker's spec (talker_source.cpp) registered, but without the speech
# engines (mt::talker), whose synthesis is no parser: fuzz_talker_stub.cpp stands in for
# make_talker_audio() (refusing), so the spec's own parsing, the talker's arguments included,
# is what runs.
mt_add_fuzzer(audio_spec
  SOURCES fuzz_audio_spec.cpp fuzz_talker_stub.cpp
          ${PROJECT_SOURCE_DIR}/firmware-host/common/src/audio_spec.cpp
          ${PROJECT_SOURCE_DIR}/firmware-host/common/src/talker_source.cpp
  LIBS mt::sim mt::hal_alsa mt::hal mt::core)
target_include_directories(fuzz_audio_spec PRIVATE ${PROJECT_SOURCE_DIR}/firmware-host/common/include
                           ${PROJECT_SOURCE_DIR}/sim/talker/include)
mt_add_fuzzer(signal SOURCES fuzz_signal.cpp LIBS mt::sim)
mt_add_fuzzer(faults SOURCES fuzz_faults.cpp LIBS mt::sim)
mt_add_fuzzer(wav SOURCES fuzz_wav.cpp fuzz_util.cpp LIBS mt::sim mt::hal)
# Device model files (what meshtalkd reads as its model): a valid small one, patched.
mt_add_fuzzer(device_model SOURCES fuzz_device_model.cpp fuzz_util.cpp LIBS mt::runtime mt::native)

add_custom_target(fuzz_targets DEPENDS ${MT_FUZZ_TARGETS})
