# meshtalkd, the on-device daemon (docs/daemon.md). Its core is the library mt::daemon (the
# Daemon class takes its devices and clock by injection, so that the tests run it in-process
# on simulated devices); meshtalkd (main.cpp) is a thin command line around it.
find_package(tomlplusplus 3 REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

# The configuration alone (no libtorch): what the unit tests and tools that only read a
# meshtalkd.toml need.
add_library(mt_daemon_config STATIC src/config.cpp)
add_library(mt::daemon_config ALIAS mt_daemon_config)
target_include_directories(mt_daemon_config PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_daemon_config PUBLIC mt::core
                      PRIVATE mt::shm tomlplusplus::tomlplusplus mt::build_flags)

add_library(mt_daemon STATIC
  src/assets.cpp
  src/notify.cpp
  src/daemon.cpp
  src/shared.cpp
  src/capture_loop.cpp
  src/inference_loop.cpp
  src/controller.cpp
  src/progress.cpp)
add_library(mt::daemon ALIAS mt_daemon)
target_include_directories(mt_daemon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_daemon
  PUBLIC mt::daemon_config mt::runtime mt::outputs mt::shm mt::hal mt::core
  PRIVATE mt::hostcommon mt::mesh PkgConfig::SYSTEMD Threads::Threads
          mt::build_flags)

add_executable(meshtalkd main.cpp)
target_link_libraries(meshtalkd PRIVATE mt::daemon mt::hostcommon mt::sim mt::core mt::build_flags)

# Installed with `cmake --install` (component meshtalkd): the daemon, its systemd unit, the
# sysusers.d entry of its dedicated user and an example configuration.
install(TARGETS meshtalkd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT meshtalkd)
# lib/, not CMAKE_INSTALL_LIBDIR: systemd looks in PREFIX/lib/systemd/system and
# PREFIX/lib/sysusers.d, never in a multiarch folder. The unit's ExecStart names the prefix
# given at configure time (-DCMAKE_INSTALL_PREFIX=/usr for a package).
set(MT_SYSTEMD_UNIT_DIR lib/systemd/system CACHE STRING
    "where meshtalkd.service is installed, relative to the prefix (or absolute)")
set(MT_SYSUSERS_DIR lib/sysusers.d CACHE STRING
    "where meshtalkd's sysusers.d entry is installed, relative to the prefix (or absolute)")
configure_file(${PROJECT_SOURCE_DIR}/firmware-host/systemd/meshtalkd.service
               ${CMAKE_CURRENT_BINARY_DIR}/meshtalkd.service @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/meshtalkd.service
        DESTINATION ${MT_SYSTEMD_UNIT_DIR} COMPONENT meshtalkd)
install(FILES ${PROJECT_SOURCE_DIR}/firmware-host/systemd/meshtalkd.sysusers
        DESTINATION ${MT_SYSUSERS_DIR} RENAME meshtalkd.conf COMPONENT meshtalkd)
# The example configuration names the model where this prefix installs it. With the prefix /usr
# it goes to /etc (where the unit looks, GNUInstallDirs' FULL_SYSCONFDIR), otherwise under the
# prefix (so that `cmake --install --prefix DIR` keeps it there).
file(READ meshtalkd.toml mt_toml)
string(REPLACE "/usr/local/share/meshtalk/" "${CMAKE_INSTALL_FULL_DATADIR}/meshtalk/" mt_toml "${mt_toml}")
file(GENERATE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/meshtalkd.toml CONTENT "${mt_toml}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS meshtalkd.toml)
if(IS_ABSOLUTE "${CMAKE_INSTALL_SYSCONFDIR}" OR CMAKE_INSTALL_FULL_SYSCONFDIR STREQUAL "/etc")
  set(mt_conf_dir ${CMAKE_INSTALL_FULL_SYSCONFDIR}/meshtalk)
else()
  set(mt_conf_dir ${CMAKE_INSTALL_SYSCONFDIR}/meshtalk)
endif()
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/meshtalkd.toml DESTINATION ${mt_conf_dir} COMPONENT meshtalkd)
