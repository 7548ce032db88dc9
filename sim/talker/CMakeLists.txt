# mt::talker: the synthetic talker. Speech half: text → 16 kHz speech and phoneme timings
# from one of its speech engines (speech_engine.h: espeak-ng speech.h, flite flite_engine.h,
# festival festival_engine.h), voice bank and splits (voices.h), sentence generator (sentences.h),
# phoneme inventory with articulatory features (phonemes.h). The animation half (phonemes →
# visemes → blendshape weights) joins this target.
pkg_check_modules(ESPEAK_NG REQUIRED IMPORTED_TARGET espeak-ng)

add_library(mt_talker STATIC
  src/split.cpp
  src/phonemes.cpp
  src/voices.cpp
  src/sentences.cpp
  src/speech.cpp
  src/speech_engine.cpp
  src/flite_engine.cpp
  src/festival_engine.cpp)
add_library(mt::talker ALIAS mt_talker)
target_include_directories(mt_talker PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_talker PUBLIC mt::core mt::hal mt::sim
                      PRIVATE PkgConfig::ESPEAK_NG mt::build_flags)
include(${CMAKE_CURRENT_SOURCE_DIR}/animation.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/dataset.cmake)
