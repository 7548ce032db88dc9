# Debian packages of the device part (README, "Debian packages"; scripts/package.sh builds and
# tests them). `cpack -G DEB` in a build configured with -DCMAKE_INSTALL_PREFIX=/usr makes one
# package per install component (cmake/MtInstall.cmake):
#   meshtalkd               the component meshtalkd: the daemon, its unit, sysusers entry,
#                           configuration (a conffile) and the shipped model with its face data
#   meshtalk-tools          the device tool `meshtalk`
#   libmeshtalk-client0     the C reader library
#   libmeshtalk-client-dev  its headers, CMake package and pkg-config file
# Dependencies on Debian's libraries come from dpkg-shlibdeps; those between these packages
# from the components' dependencies (same version). The maintainer scripts, copyright and
# changelog are in firmware-host/debian/.
if(NOT CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  # The unit, the configuration and the maintainer scripts name /usr and /etc paths.
  return()
endif()

set(mt_deb_dir ${PROJECT_SOURCE_DIR}/firmware-host/debian)
set(mt_deb_out ${CMAKE_BINARY_DIR}/debian)
file(MAKE_DIRECTORY ${mt_deb_out}/meshtalkd)

# The changelog names the version the packages get: they must agree.
file(STRINGS ${mt_deb_dir}/changelog mt_changelog_head LIMIT_COUNT 1)
if(NOT mt_changelog_head MATCHES "^meshtalk \\(${PROJECT_VERSION}\\) ")
  message(FATAL_ERROR "firmware-host/debian/changelog starts with '${mt_changelog_head}': its "
                      "first entry must be version ${PROJECT_VERSION} (project() in CMakeLists.txt)")
endif()
execute_process(COMMAND gzip -9 -n -c ${mt_deb_dir}/changelog
                OUTPUT_FILE ${mt_deb_out}/changelog.gz RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "gzip of firmware-host/debian/changelog failed (${rc})")
endif()

# copyright: the project's; meshtalkd's adds the face data's MIT license (models/LICENSE.facekit).
set(MT_FACEKIT_COPYRIGHT "")
configure_file(${mt_deb_dir}/copyright.in ${mt_deb_out}/copyright @ONLY)
file(READ ${PROJECT_SOURCE_DIR}/models/LICENSE.facekit mt_facekit)
string(REGEX REPLACE ".*(Permission is hereby)" "\\1" mt_facekit_terms "${mt_facekit}")
string(STRIP "${mt_facekit_terms}" mt_facekit_terms)
string(REGEX REPLACE "\n\n" "\n.\n" mt_facekit_terms "${mt_facekit_terms}")
string(REGEX REPLACE "\n" "\n " mt_facekit_terms "${mt_facekit_terms}")
set(MT_FACEKIT_COPYRIGHT "
Files: usr/share/meshtalk/template.ply usr/share/meshtalk/expressions.bin
Copyright: 2020 USC Institute for Creative Technologies
Comment: data of the ICT FaceKit face model: its neutral face and expression shapes
License: Expat
 ${mt_facekit_terms}")
configure_file(${mt_deb_dir}/copyright.in ${mt_deb_out}/meshtalkd/copyright @ONLY)

# /usr/share/doc/PACKAGE/{copyright,changelog.gz}, which Debian policy asks of every package.
foreach(pair meshtalkd:meshtalkd meshtalk_cli:meshtalk-tools
             meshtalk_client:libmeshtalk-client0 meshtalk_client_dev:libmeshtalk-client-dev)
  string(REPLACE ":" ";" pair "${pair}")
  list(GET pair 0 component)
  list(GET pair 1 package)
  set(copyright ${mt_deb_out}/copyright)
  if(component STREQUAL "meshtalkd")
    set(copyright ${mt_deb_out}/meshtalkd/copyright)
  endif()
  install(FILES ${copyright} ${mt_deb_out}/changelog.gz
          DESTINATION ${CMAKE_INSTALL_DATAROOTDIR}/doc/${package} COMPONENT ${component})
  string(TOUPPER ${component} upper)
  set(CPACK_DEBIAN_${upper}_PACKAGE_NAME ${package})
endforeach()

# The user's manuals beside the copyright: meshtalkd's (its --help points to docs/daemon.md),
# the avatars' outputs and the security model.
install(FILES ${PROJECT_SOURCE_DIR}/docs/daemon.md ${PROJECT_SOURCE_DIR}/docs/avatars.md
              ${PROJECT_SOURCE_DIR}/docs/security.md
        DESTINATION ${CMAKE_INSTALL_DATAROOTDIR}/doc/meshtalkd COMPONENT meshtalkd)

# Manual pages from each program's --help and --version and firmware-host/debian/PROGRAM.h2m
# (help2man; under the emulator in a cross build), gzipped as Debian wants them.
find_program(MT_HELP2MAN help2man)
if(MT_HELP2MAN)
  foreach(spec "meshtalkd:8:the face of the wearer's voice, live (microphone, MeshTalk, shared memory)"
               "meshtalk:1:the meshtalk device tool (feed, watch, record, bench the face mesh)")
    string(REGEX MATCH "^([^:]+):([0-9]):(.*)$" _ "${spec}")
    set(program ${CMAKE_MATCH_1})
    set(section ${CMAKE_MATCH_2})
    set(summary ${CMAKE_MATCH_3})
    set(runner ${mt_deb_out}/run-${program})
    list(JOIN CMAKE_CROSSCOMPILING_EMULATOR " " emulator)
    file(GENERATE OUTPUT ${runner}
         CONTENT "#!/bin/sh\nexec ${emulator} $<TARGET_FILE:${program}> \"$@\"\n"
         FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE)
    set(page ${mt_deb_out}/${program}.${section}.gz)
    add_custom_command(OUTPUT ${page}
      COMMAND ${MT_HELP2MAN} --no-info --section=${section} --name=${summary}
              --include=${mt_deb_dir}/${program}.h2m --output=${mt_deb_out}/${program}.${section} ${runner}
      COMMAND gzip -9 -n -f ${mt_deb_out}/${program}.${section}
      DEPENDS ${program} ${mt_deb_dir}/${program}.h2m
      COMMENT "Writing the manual page ${program}(${section}) from its --help" VERBATIM)
    add_custom_target(man_${program} ALL DEPENDS ${page})
    set(component meshtalkd)
    if(program STREQUAL "meshtalk")
      set(component meshtalk_cli)
    endif()
    install(FILES ${page} DESTINATION ${CMAKE_INSTALL_MANDIR}/man${section} COMPONENT ${component})
  endforeach()
else()
  message(WARNING "help2man not found: the packages get no manual pages (scripts/package.sh "
                  "installs it)")
endif()

# conffiles and the maintainer scripts (dpkg wants them 0755, conffiles 0644).
file(WRITE ${mt_deb_out}/conffiles "${CMAKE_INSTALL_FULL_SYSCONFDIR}/meshtalk/meshtalkd.toml\n")
set(CPACK_DEBIAN_MESHTALKD_PACKAGE_CONTROL_EXTRA
    ${mt_deb_out}/conffiles ${mt_deb_dir}/postinst ${mt_deb_dir}/prerm ${mt_deb_dir}/postrm)
set(CPACK_DEBIAN_MESHTALKD_PACKAGE_CONTROL_STRICT_PERMISSION ON)
# The library's package: the ldconfig trigger, and lintian told why CPack's ldconfig calls stay.
configure_file(${mt_deb_dir}/libmeshtalk-client0.triggers ${mt_deb_out}/client/triggers COPYONLY)
set(CPACK_DEBIAN_MESHTALK_CLIENT_PACKAGE_CONTROL_EXTRA ${mt_deb_out}/client/triggers)
install(FILES ${mt_deb_dir}/libmeshtalk-client0.lintian-overrides
        DESTINATION ${CMAKE_INSTALL_DATAROOTDIR}/lintian/overrides RENAME libmeshtalk-client0
        COMPONENT meshtalk_client)

set(CPACK_GENERATOR DEB)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL meshtalkd meshtalk_cli meshtalk_client meshtalk_client_dev)
set(CPACK_PACKAGE_NAME meshtalk)
set(CPACK_PACKAGE_VENDOR "meshtalk-edge")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DIRECTORY ${CMAKE_BINARY_DIR}/packages)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "meshtalk-edge developers <meshtalk-edge@example.invalid>")
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# The tool links libmeshtalk-client.so.0 of this build: dpkg-shlibdeps finds it there, and the
# dependency on its package comes from the components' (below).
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS_PRIVATE_DIRS ${CMAKE_LIBRARY_OUTPUT_DIRECTORY})
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_ENABLE_COMPONENT_DEPENDS ON)
if(CMAKE_CROSSCOMPILING)
  if(NOT CMAKE_SYSTEM_PROCESSOR STREQUAL "aarch64")
    message(FATAL_ERROR "Debian packages: no architecture known for ${CMAKE_SYSTEM_PROCESSOR}")
  endif()
  set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE arm64)
  # dpkg-shlibdeps finds the target's libraries in the sysroot, reads them with the target's
  # objdump (DEB_HOST_ARCH), and asks the sysroot's dpkg database which package holds each
  # (scripts/cross-arm64.sh records the extracted packages there).
  list(APPEND CPACK_DEBIAN_PACKAGE_SHLIBDEPS_PRIVATE_DIRS
       ${CMAKE_SYSROOT}/lib/${CMAKE_LIBRARY_ARCHITECTURE}
       ${CMAKE_SYSROOT}/usr/lib/${CMAKE_LIBRARY_ARCHITECTURE})
  file(WRITE ${mt_deb_out}/cpack-env.cmake
       "set(ENV{DPKG_ADMINDIR} \"${CMAKE_SYSROOT}/var/lib/dpkg\")\n"
       "set(ENV{DEB_HOST_ARCH} arm64)\n")
  set(CPACK_PROJECT_CONFIG_FILE ${mt_deb_out}/cpack-env.cmake)
endif()

set(CPACK_COMPONENT_MESHTALK_CLI_DEPENDS meshtalk_client)
set(CPACK_COMPONENT_MESHTALK_CLIENT_DEV_DEPENDS meshtalk_client)
# A shlibs file for the library's package (the only one with a shared library), so that programs
# built against it depend on it.
set(CPACK_DEBIAN_PACKAGE_GENERATE_SHLIBS ON)
set(CPACK_DEBIAN_PACKAGE_GENERATE_SHLIBS_POLICY ">=")

set(CPACK_DEBIAN_MESHTALKD_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_MESHTALK_CLI_PACKAGE_SECTION utils)
set(CPACK_DEBIAN_MESHTALK_CLIENT_PACKAGE_SECTION libs)
set(CPACK_DEBIAN_MESHTALK_CLIENT_DEV_PACKAGE_SECTION libdevel)
# systemd-sysusers (or passwd's tools) makes the user; init-system-helpers (essential) enables
# the unit.
set(CPACK_DEBIAN_MESHTALKD_PACKAGE_RECOMMENDS "systemd")
set(CPACK_DEBIAN_MESHTALKD_PACKAGE_DEPENDS "passwd")

set(CPACK_COMPONENT_MESHTALKD_DESCRIPTION
    "face animation from the wearer's voice, live (daemon)
meshtalkd listens to a microphone, runs a quantized MeshTalk model on the CPU
and publishes the animated 3D face mesh, its ARKit blendshape weights and
visemes 30 times a second over shared memory, within about 150 ms of the
sound; it can also send the weights to avatars (Live Link Face, VMC and
VRChat OSC). A systemd service running as the user meshtalk, with the shipped
model and its face data.")
set(CPACK_COMPONENT_MESHTALK_CLI_DESCRIPTION
    "face animation from the voice: the device tool
meshtalk watches, records and benchmarks the shared-memory face mesh that
meshtalkd publishes, and feeds it audio.")
set(CPACK_COMPONENT_MESHTALK_CLIENT_DESCRIPTION
    "face animation from the voice: shared-memory reader library
libmeshtalk-client reads the face meshes and blendshape weights that meshtalkd
publishes, from any process, without ever blocking the daemon.")
set(CPACK_COMPONENT_MESHTALK_CLIENT_DEV_DESCRIPTION
    "face animation from the voice: shared-memory reader library (development)
The C headers of libmeshtalk-client, its CMake package (MeshtalkClient,
target Meshtalk::client) and its pkg-config file (meshtalk-client).")

include(CPack)
