# firmware-host/common/: what the host programs share.
#   mt::hostcommon    device side, linked by meshtalkd and the tool: turning an audio source
#                     description (alsa:NAME, sim:FILE.wav, sim:tone:HZ, ...) into an
#                     AudioSource, and a GPIO chip description (gpiod:CHIP, none) into a
#                     chip, each with the back ends a program registers besides (sim GPIO)
#   mt::talker_source lab side: the synthetic talker as a microphone signal and its spec,
#                     sim:talker:SEED, which the lab tool and the tests register (not meshtalkd:
#                     it brings the speech engines, mt::talker)
add_library(mt_hostcommon STATIC src/audio_spec.cpp src/gpio_spec.cpp)
add_library(mt::hostcommon ALIAS mt_hostcommon)
target_include_directories(mt_hostcommon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_hostcommon PUBLIC mt::hal mt::sim mt::core
                      PRIVATE mt::hal_alsa mt::hal_gpiod mt::build_flags)

if(MT_LAB)
  add_library(mt_talker_source STATIC src/talker_source.cpp src/talker_audio.cpp)
  add_library(mt::talker_source ALIAS mt_talker_source)
  target_link_libraries(mt_talker_source PUBLIC mt::hostcommon mt::talker mt::sim
                        PRIVATE mt::build_flags)
endif()
