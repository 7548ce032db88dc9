# mt::sim: simulated devices (audio replay and synthesis, fault injection, GPIO chip), part of
# the device: the tests and the demo drive meshtalkd through them.
pkg_check_modules(SNDFILE REQUIRED IMPORTED_TARGET sndfile)

add_library(mt_sim STATIC
  src/sim_audio_source.cpp
  src/signal.cpp
  src/wav_file.cpp
  src/fault_injecting_source.cpp)
add_library(mt::sim ALIAS mt_sim)
target_include_directories(mt_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_sim PUBLIC mt::hal PRIVATE PkgConfig::SNDFILE mt::build_flags)

# Simulated GPIO chip sources join mt_sim.
include(${CMAKE_CURRENT_SOURCE_DIR}/gpio.cmake)
# The lab (MT_LAB): the synthetic world and its tool.
if(MT_LAB)
  add_subdirectory(render)
  add_subdirectory(facekit)
  add_subdirectory(talker)
  add_subdirectory(align)
  add_subdirectory(lab)
endif()
