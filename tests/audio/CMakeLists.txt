mt_add_gtest(audio_test
  SOURCES audio_conformance_test.cpp alsa_source_test.cpp alsa_recovery_test.cpp convert_test.cpp
          fault_injection_test.cpp sim_audio_test.cpp
  LIBS mt::sim mt::hal_alsa
  LABELS unit)

# mtfault: an alsa-lib external I/O plugin, a capture PCM that overruns, suspends and
# disappears on command (fault_pcm_plugin.c). alsa_recovery_test.cpp loads it by absolute path
# from the ALSA configuration it writes, so nothing is installed.
pkg_check_modules(MT_FAULTPCM_ALSA REQUIRED IMPORTED_TARGET alsa)
add_library(mt_alsa_faultpcm MODULE fault_pcm_plugin.c)
target_link_libraries(mt_alsa_faultpcm PRIVATE PkgConfig::MT_FAULTPCM_ALSA mt::build_flags)
# <alsa/global.h> exports the plugin's version symbol (_snd_pcm_mtfault_open_dlsym_pcm_001,
# which alsa-lib looks up before loading it) only when PIC is defined.
target_compile_definitions(mt_alsa_faultpcm PRIVATE PIC)
set_target_properties(mt_alsa_faultpcm PROPERTIES
  PREFIX "lib" OUTPUT_NAME asound_module_pcm_mtfault
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_dependencies(audio_test mt_alsa_faultpcm)
target_compile_definitions(audio_test PRIVATE
  MT_FAULT_PCM_PLUGIN="$<TARGET_FILE:mt_alsa_faultpcm>")
