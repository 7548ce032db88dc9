# ctest -R shm_install: installs the client and the CLI into a scratch prefix, then builds a
# separate C project against it with find_package(MeshtalkClient) and with pkg-config.
#   cmake -DBUILD_DIR=... -DSOURCE_DIR=... -DWORK_DIR=... -DGENERATOR=... [-DSANITIZE=...]
#         -P shm_install_test.cmake
# In a sanitizer build the installed library is instrumented, so the consumer is built with
# the same -fsanitize (the runtime must come first).
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  set(RUN_OUTPUT "${out}" PARENT_SCOPE)
endfunction()

file(REMOVE_RECURSE ${WORK_DIR})
set(san_flags "")
if(SANITIZE)
  set(san_flags -fsanitize=${SANITIZE})
endif()
set(prefix ${WORK_DIR}/prefix)
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix} --component meshtalk_client)
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix} --component meshtalk_client_dev)
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix} --component meshtalk_cli)
run(${prefix}/bin/meshtalk --help)

run(${CMAKE_COMMAND} -S ${SOURCE_DIR}/install_consumer -B ${WORK_DIR}/consumer -G ${GENERATOR}
    -DCMAKE_PREFIX_PATH=${prefix} "-DCMAKE_C_FLAGS=${san_flags}")
run(${CMAKE_COMMAND} --build ${WORK_DIR}/consumer)
run(${WORK_DIR}/consumer/consumer)
message(STATUS "find_package consumer: ${RUN_OUTPUT}")

find_program(PKG_CONFIG pkg-config)
find_program(CC NAMES cc gcc)
if(PKG_CONFIG AND CC)
  file(GLOB pc_dir LIST_DIRECTORIES true ${prefix}/lib*/pkgconfig ${prefix}/lib/*/pkgconfig)
  set(ENV{PKG_CONFIG_PATH} "${pc_dir}")
  run(${PKG_CONFIG} --cflags --libs meshtalk-client)
  separate_arguments(flags UNIX_COMMAND "${RUN_OUTPUT}")
  run(${PKG_CONFIG} --variable=libdir meshtalk-client)
  string(STRIP "${RUN_OUTPUT}" libdir)
  run(${CC} -std=c11 -Wall -Wextra -Wpedantic -Werror ${san_flags} ${SOURCE_DIR}/install_consumer/main.c
      ${flags} -Wl,-rpath,${libdir} -o ${WORK_DIR}/pc_consumer)
  run(${WORK_DIR}/pc_consumer)
  message(STATUS "pkg-config consumer: ${RUN_OUTPUT}")
endif()
file(REMOVE_RECURSE ${WORK_DIR})
