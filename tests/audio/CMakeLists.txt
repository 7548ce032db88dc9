mt_add_gtest(audio_test
  SOURCES audio_conformance_test.cpp alsa_source_test.cpp convert_test.cpp
          fault_injection_test.cpp sim_audio_test.cpp
  LIBS mt::sim mt::hal_alsa
  LABELS unit)
