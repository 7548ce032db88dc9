# The animation half of mt::talker (animation.h): phonemes and audio → blendshape weights of
# the ICT face model, with the upper face (blinks, brows, gaze) and speaker styles.
target_sources(mt_talker PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/src/animation.cpp
  ${CMAKE_CURRENT_LIST_DIR}/src/upper_face.cpp
  ${CMAKE_CURRENT_LIST_DIR}/src/speaker_style.cpp)
target_link_libraries(mt_talker PUBLIC mt::facekit)
