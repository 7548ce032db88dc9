# Install rules (DESIGN.md, "Folders and targets"). Components:
#   meshtalk_client      libmeshtalk-client.so.0, the shared library alone
#   meshtalk_client_dev  its C headers (include/meshtalk/), the link libmeshtalk-client.so, the
#                        CMake package MeshtalkClient (imported target Meshtalk::client) and
#                        meshtalk-client.pc
#   meshtalk_cli     the device tool `meshtalk`
#   meshtalkd        the daemon, its unit, sysusers entry and example configuration
#                    (firmware-host/daemon/CMakeLists.txt), the shipped model and its template
#   meshtalk_lab     the lab's tool `meshtalk-lab` (MT_LAB builds only)
# Debian packages of the first four: cmake/MtPackage.cmake (scripts/package.sh).
# Another project then uses:  find_package(MeshtalkClient 0.1 REQUIRED)
#                             target_link_libraries(app PRIVATE Meshtalk::client)
# or:                         cc app.c $(pkg-config --cflags --libs meshtalk-client)
include(CMakePackageConfigHelpers)

# The installed binaries find the installed libraries beside them; in a system prefix (/usr) the
# dynamic linker's own search finds them and an RPATH there is only a hazard (Debian forbids it).
if(NOT CMAKE_INSTALL_FULL_LIBDIR IN_LIST CMAKE_C_IMPLICIT_LINK_DIRECTORIES)
  set_target_properties(meshtalkd meshtalk PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
endif()

set(MT_CLIENT_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/MeshtalkClient)

install(TARGETS meshtalk-client EXPORT MeshtalkClientTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT meshtalk_client
          NAMELINK_COMPONENT meshtalk_client_dev
  PUBLIC_HEADER DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/meshtalk COMPONENT meshtalk_client_dev)
install(EXPORT MeshtalkClientTargets
  NAMESPACE Meshtalk::
  FILE MeshtalkClientTargets.cmake
  DESTINATION ${MT_CLIENT_CMAKE_DIR}
  COMPONENT meshtalk_client_dev)

file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/MeshtalkClientConfig.cmake.in [=[
@PACKAGE_INIT@
# Imported target Meshtalk::client: libmeshtalk-client and its C headers <meshtalk/client.h>.
include("${CMAKE_CURRENT_LIST_DIR}/MeshtalkClientTargets.cmake")
check_required_components(MeshtalkClient)
]=])
configure_package_config_file(${CMAKE_CURRENT_BINARY_DIR}/MeshtalkClientConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/MeshtalkClientConfig.cmake
  INSTALL_DESTINATION ${MT_CLIENT_CMAKE_DIR})
# 0.x: minor versions may change the API, so only the same minor version is compatible.
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/MeshtalkClientConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/MeshtalkClientConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/MeshtalkClientConfigVersion.cmake
  DESTINATION ${MT_CLIENT_CMAKE_DIR} COMPONENT meshtalk_client_dev)

# pkg-config file; paths relative to its own folder so that `cmake --install --prefix` and a
# moved tree both work.
file(RELATIVE_PATH MT_PC_TO_PREFIX /${CMAKE_INSTALL_LIBDIR}/pkgconfig /)
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/meshtalk-client.pc.in [=[
prefix=${pcfiledir}/@MT_PC_TO_PREFIX@
libdir=${prefix}/@CMAKE_INSTALL_LIBDIR@
includedir=${prefix}/@CMAKE_INSTALL_INCLUDEDIR@

Name: meshtalk-client
Description: Reader of meshtalk face meshes from shared memory (C API)
Version: @PROJECT_VERSION@
Cflags: -I${includedir}
Libs: -L${libdir} -lmeshtalk-client
]=])
configure_file(${CMAKE_CURRENT_BINARY_DIR}/meshtalk-client.pc.in
  ${CMAKE_CURRENT_BINARY_DIR}/meshtalk-client.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/meshtalk-client.pc
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT meshtalk_client_dev)

install(TARGETS meshtalk RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT meshtalk_cli)

# The shipped model (its device model file), its template and its expression shapes, where
# meshtalkd.toml looks (DATADIR/meshtalk). The face data is written by the build from the face
# model (sim/lab/CMakeLists.txt): a device-only build installs what a lab build left in models/,
# if anything.
install(FILES ${PROJECT_SOURCE_DIR}/models/model_int8.mtd
  DESTINATION ${CMAKE_INSTALL_DATADIR}/meshtalk COMPONENT meshtalkd)
install(FILES ${PROJECT_SOURCE_DIR}/models/template.ply ${PROJECT_SOURCE_DIR}/models/expressions.bin
              ${PROJECT_SOURCE_DIR}/models/LICENSE.facekit
  DESTINATION ${CMAKE_INSTALL_DATADIR}/meshtalk COMPONENT meshtalkd OPTIONAL)
if(MT_LAB)
  install(TARGETS meshtalk-lab RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT meshtalk_lab)
endif()
