# The shared-memory transport: layout, writer, C client, processes, command line, install.

# The layout as a C11 compiler sees it (its own target: the test binary's flags are C++-only).
add_library(shm_layout_c_check STATIC shm_layout_c_check.c)
target_link_libraries(shm_layout_c_check PRIVATE Meshtalk::client mt::build_flags)

mt_add_gtest(shm_layout_test SOURCES shm_layout_test.cpp
             LIBS shm_layout_c_check Meshtalk::client LABELS unit)
mt_add_gtest(shm_writer_test SOURCES shm_writer_test.cpp LIBS mt::shm Meshtalk::client LABELS unit)
mt_add_gtest(shm_client_test SOURCES shm_client_test.cpp LIBS mt::shm Meshtalk::client LABELS unit)
mt_add_gtest(shm_multiprocess_test SOURCES shm_multiprocess_test.cpp
             LIBS mt::shm Meshtalk::client LABELS integration)
# The device tool (meshtalk: no libtorch), so it runs in the sanitizer pass too.
mt_add_gtest(shm_cli_test SOURCES shm_cli_test.cpp
             LIBS mt::shm Meshtalk::client OpenMeshCore LABELS integration RUN_SERIAL)
target_compile_definitions(shm_cli_test PRIVATE MESHTALK_BIN="$<TARGET_FILE:meshtalk>")
add_dependencies(shm_cli_test meshtalk)

# Installing: the package config, the pkg-config file and the headers work from outside.
add_test(NAME shm_install
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}
          -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_test -DGENERATOR=${CMAKE_GENERATOR}
          -DSANITIZE=${MT_SANITIZE}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/shm_install_test.cmake)
set_tests_properties(shm_install PROPERTIES LABELS integration TIMEOUT 120)
# See firmware-host/CMakeLists.txt: a GCC 12 false positive inside OpenMesh under -fsanitize.
set_source_files_properties(shm_cli_test.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)
mt_slow_when_sanitized(shm_install)
