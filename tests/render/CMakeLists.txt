# mt::render: rasteriser, cameras, PNG, video through ffmpeg, mesh folders.
pkg_check_modules(PNG REQUIRED IMPORTED_TARGET libpng)  # the tests read PNGs with libpng directly
mt_add_gtest(render_test
  SOURCES renderer_test.cpp png_test.cpp video_writer_test.cpp mesh_source_test.cpp
  LIBS mt::render PkgConfig::PNG
  LABELS unit)
# The face data lives beside the repository (../shared/facekit); tests skip without it.
target_compile_definitions(render_test PRIVATE MT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
