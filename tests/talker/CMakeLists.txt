mt_add_gtest(talker_test
  SOURCES phonemes_test.cpp voices_test.cpp sentences_test.cpp speech_test.cpp
          speech_engine_test.cpp flite_engine_test.cpp festival_engine_test.cpp
  LIBS mt::talker
  LABELS unit)

# Speed measurement (not a test): talker_speed [seconds-of-audio] [threads].
add_executable(talker_speed talker_speed.cpp)
target_link_libraries(talker_speed PRIVATE mt::talker mt::facekit mt::build_flags mt_test_flags)
set_target_properties(talker_speed PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
include(${CMAKE_CURRENT_SOURCE_DIR}/animation.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/dataset.cmake)
