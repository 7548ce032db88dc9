# meshtalkd (firmware-host/daemon/, docs/daemon.md):
#   daemon_unit_test         the ring and the configuration (no model)                unit
#   daemon_test              a Daemon on simulated devices in this process, on a
#                            fast-forward clock: pipeline, faults, reloads, GPIO,
#                            the LosslessSource that paces it                        sim
#   daemon_integration_test  real time (latency, CPU, starvation, resume), the talker,
#                            the soak, lip error against `meshtalk-lab eval`             integration
#   meshtalkd_test           the binary: signals, systemd, --check-config, a second
#                            daemon, `meshtalk watch`                                integration
#   bad_input_test           the binaries handed broken files, flags and specs      integration
#   meshtalkd_unit_verify    systemd-analyze verify of the unit                      unit
set(MT_TEST_MODELS ${PROJECT_SOURCE_DIR}/build-test-models)

# Every binary that links libtorch pays its start-up (a second or more on a loaded machine) once
# per test case (gtest_discover_tests): the suites that do not run a model in-process do not
# link it.
mt_add_gtest(daemon_unit_test
  SOURCES spsc_ring_test.cpp config_test.cpp
  LIBS mt::daemon_config
  LABELS unit)
target_compile_definitions(daemon_unit_test PRIVATE MT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

mt_add_gtest(daemon_test
  SOURCES daemon_test.cpp daemon_faults_test.cpp daemon_gpio_test.cpp daemon_test_util.cpp
          process_util.cpp progress_test.cpp
  LIBS mt::daemon mt::hostcommon mt::sim mt::facekit Meshtalk::client PkgConfig::LIBLO
  LABELS sim
  FIXTURES test_models)
target_compile_definitions(daemon_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}")

mt_add_gtest(daemon_integration_test
  SOURCES daemon_integration_test.cpp daemon_test_util.cpp process_util.cpp
  LIBS mt::daemon mt::sim mt::talker_source mt::talker mt::facekit mt::metrics mt::torchscript
       Meshtalk::client
  LABELS integration
  FIXTURES test_models
  RUN_SERIAL TORCH)
target_compile_definitions(daemon_integration_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}"
  MESHTALK_BIN="$<TARGET_FILE:meshtalk>" MESHTALK_LAB_BIN="$<TARGET_FILE:meshtalk-lab>")
add_dependencies(daemon_integration_test meshtalk meshtalk-lab)

# The meshtalkd binary from outside (signals, systemd notifications, --check-config, a second
# daemon, `meshtalk watch` on its segment). No libtorch anywhere (meshtalkd runs the device
# model file), so it runs under the sanitizers too, on the models the normal build made.
mt_add_gtest(meshtalkd_test
  SOURCES meshtalkd_cli_test.cpp process_util.cpp
  LIBS mt::core mt::shm PkgConfig::LIBLO
  LABELS integration
  FIXTURES test_models
  RUN_SERIAL)
target_compile_definitions(meshtalkd_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}"
  MESHTALKD_BIN="$<TARGET_FILE:meshtalkd>" MESHTALK_BIN="$<TARGET_FILE:meshtalk>")
add_dependencies(meshtalkd_test meshtalkd meshtalk)

# The bad-input table: meshtalkd and meshtalk handed broken files, flags and specs (issue 21).
# Each row is a short process of its own, so ctest may run them side by side.
mt_add_gtest(bad_input_test
  SOURCES bad_input_test.cpp process_util.cpp
  LIBS mt::core mt::shm
  LABELS integration
  FIXTURES test_models
  TORCH)
target_compile_definitions(bad_input_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}"
  MESHTALKD_BIN="$<TARGET_FILE:meshtalkd>" MESHTALK_BIN="$<TARGET_FILE:meshtalk>"
  MESHTALK_LAB_BIN="$<TARGET_FILE:meshtalk-lab>")
add_dependencies(bad_input_test meshtalkd meshtalk meshtalk-lab)

# The systemd unit as systemd reads it (skipped where systemd-analyze is absent). Its
# ExecStart is pointed at the built binary, which verify requires to exist.
find_program(MT_SYSTEMD_ANALYZE systemd-analyze)
if(MT_SYSTEMD_ANALYZE)
  set(unit_in ${CMAKE_BINARY_DIR}/firmware-host/daemon/meshtalkd.service)
  set(unit_out ${CMAKE_CURRENT_BINARY_DIR}/unit-check/meshtalkd.service)
  add_test(NAME meshtalkd_unit_verify
           COMMAND sh -c "mkdir -p '${CMAKE_CURRENT_BINARY_DIR}/unit-check' && sed 's#^ExecStart=[^ ]*#ExecStart=$<TARGET_FILE:meshtalkd>#' '${unit_in}' > '${unit_out}' && '${MT_SYSTEMD_ANALYZE}' verify --man=no '${unit_out}'")
  set_tests_properties(meshtalkd_unit_verify PROPERTIES LABELS unit TIMEOUT 60)
  mt_slow_when_sanitized(meshtalkd_unit_verify)  # needs meshtalkd built
endif()
