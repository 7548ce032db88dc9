# Tests of the talker's animation half (sim/talker/include/mt/talker/animation.h).
mt_add_gtest(animation_test
  SOURCES ${CMAKE_CURRENT_LIST_DIR}/animation_test.cpp
  LIBS mt::talker mt::facekit
  LABELS unit)
