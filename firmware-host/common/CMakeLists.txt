# mt::hostcommon: what the host programs share (the `meshtalk` tool and `meshtalkd`): turning an
# audio source description (alsa:NAME, sim:FILE.wav, sim:talker:SEED, sim:tone:HZ, ...) into an
# AudioSource, and the synthetic talker as a microphone signal.
add_library(mt_hostcommon STATIC
  src/audio_spec.cpp
  src/talker_audio.cpp)
add_library(mt::hostcommon ALIAS mt_hostcommon)
target_include_directories(mt_hostcommon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_hostcommon PUBLIC mt::hal mt::sim mt::talker mt::core
                      PRIVATE mt::hal_alsa mt::build_flags)
