# mt::talker: the synthetic talker. Speech half: text → 16 kHz speech and phoneme timings with
# espeak-ng (speech.h), voice bank and splits (voices.h), sentence generator (sentences.h),
# phoneme inventory with articulatory features (phonemes.h). The animation half (phonemes →
# visemes → blendshape weights) joins this target.
pkg_check_modules(ESPEAK_NG REQUIRED IMPORTED_TARGET espeak-ng)

add_library(mt_talker STATIC
  src/split.cpp
  src/phonemes.cpp
  src/voices.cpp
  src/sentences.cpp
  src/speech.cpp)
add_library(mt::talker ALIAS mt_talker)
target_include_directories(mt_talker PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_talker PUBLIC mt::core mt::hal mt::sim
                      PRIVATE PkgConfig::ESPEAK_NG mt::build_flags)
include(${CMAKE_CURRENT_SOURCE_DIR}/animation.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/dataset.cmake)
