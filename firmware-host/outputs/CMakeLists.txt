# mt::outputs: the senders that carry meshtalkd's blendshape weights to the engines avatars run
# in (docs/avatars.md): a non-blocking UDP destination and the Live Link Face packet (Unreal).
# Device part: no library beyond the C++ runtime.
add_library(mt_outputs STATIC
  src/udp.cpp
  src/livelink.cpp)
add_library(mt::outputs ALIAS mt_outputs)
target_include_directories(mt_outputs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_outputs PUBLIC mt::core PRIVATE mt::runtime mt::build_flags)
