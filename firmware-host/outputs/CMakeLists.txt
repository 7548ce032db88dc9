# mt::outputs: the senders that carry meshtalkd's blendshape weights to the engines avatars run
# in (docs/avatars.md): a non-blocking UDP destination, the Live Link Face packet (Unreal) and
# OSC (VMC, VRChat) encoded by liblo. Device part.
pkg_check_modules(LIBLO REQUIRED IMPORTED_TARGET GLOBAL liblo)  # GLOBAL: its tests decode with it
add_library(mt_outputs STATIC
  src/udp.cpp
  src/livelink.cpp
  src/osc.cpp
  src/osc_tables.cpp)
add_library(mt::outputs ALIAS mt_outputs)
target_include_directories(mt_outputs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_outputs PUBLIC mt::core PRIVATE mt::runtime mt::build_flags
  PkgConfig::LIBLO)
