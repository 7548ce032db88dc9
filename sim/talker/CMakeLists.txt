# mt::talker: the synthetic talker. Speech half: text → 16 kHz speech and phoneme timings
# from one of its speech engines (speech_engine.h: espeak-ng speech.h, flite flite_engine.h,
# festival festival_engine.h), voice bank and splits (voices.h), sentence generator (sentences.h),
# phoneme inventory with articulatory features (phonemes.h). The animation half (phonemes →
# visemes → blendshape weights) joins this target.
pkg_check_modules(ESPEAK_NG REQUIRED IMPORTED_TARGET espeak-ng)

# flite (flite_engine.h): no pkg-config file; the library, its English lexicon and language, and
# its five compiled-in voices.
find_path(FLITE_INCLUDE_DIR flite/flite.h)
if(NOT FLITE_INCLUDE_DIR)
  message(FATAL_ERROR "flite headers (flite/flite.h) not found: install Debian's flite1-dev "
                      "(scripts/setup.sh)")
endif()
set(FLITE_LIBRARIES)
foreach(lib flite_cmu_us_awb flite_cmu_us_kal flite_cmu_us_kal16 flite_cmu_us_rms
            flite_cmu_us_slt flite_usenglish flite_cmulex flite)
  find_library(FLITE_LIB_${lib} ${lib})
  if(NOT FLITE_LIB_${lib})
    message(FATAL_ERROR "lib${lib}.so not found: install Debian's flite1-dev (scripts/setup.sh)")
  endif()
  list(APPEND FLITE_LIBRARIES ${FLITE_LIB_${lib}})
endforeach()

add_library(mt_talker STATIC
  src/split.cpp
  src/phonemes.cpp
  src/voices.cpp
  src/sentences.cpp
  src/speech.cpp
  src/speech_engine.cpp
  src/flite_engine.cpp
  src/fork_server.cpp
  src/stop_closure.cpp
  src/festival_engine.cpp)
add_library(mt::talker ALIAS mt_talker)
target_include_directories(mt_talker PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_talker PUBLIC mt::core mt::hal mt::sim
                      PRIVATE PkgConfig::ESPEAK_NG ${FLITE_LIBRARIES} m mt::build_flags)
target_include_directories(mt_talker SYSTEM PRIVATE ${FLITE_INCLUDE_DIR})
include(${CMAKE_CURRENT_SOURCE_DIR}/animation.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/dataset.cmake)
