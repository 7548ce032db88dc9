# mt::facekit: the face model, mesh files, region masks, importer, folder lookup (label unit).
# Tests that need ../shared/facekit skip when it is absent.
mt_add_gtest(facekit_test
  SOURCES
    facekit_test_util.cpp
    face_model_test.cpp
    import_test.cpp
    locate_test.cpp
    mesh_io_test.cpp
    region_masks_test.cpp
  LIBS mt::facekit mt::runtime
  LABELS unit)

# The `meshtalk-lab facekit` command, compiled in-process with the CLI's parser and dispatcher.
set(MT_LAB_DIR ${PROJECT_SOURCE_DIR}/sim/lab)
mt_add_gtest(facekit_cli_test
  SOURCES
    facekit_test_util.cpp
    cmd_facekit_test.cpp
    ${MT_LAB_DIR}/cmd_facekit.cpp
    ${MT_LAB_DIR}/lab_commands.cpp
  LIBS mt::facekit mt::cli mt::runtime
  LABELS unit)
