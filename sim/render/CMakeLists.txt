# mt::render: a software rasteriser for looking at face meshes (data and model output),
# PNG output (libpng), H.264 video through an ffmpeg child process, and frame sources
# (a folder of PLY/OBJ meshes, read with mt::mesh).
pkg_check_modules(PNG REQUIRED IMPORTED_TARGET libpng)

add_library(mt_render STATIC
  src/camera.cpp
  src/renderer.cpp
  src/png.cpp
  src/video_writer.cpp
  src/mesh_source.cpp)
add_library(mt::render ALIAS mt_render)
target_include_directories(mt_render PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_render PUBLIC mt::core PRIVATE PkgConfig::PNG mt::mesh mt::build_flags)
