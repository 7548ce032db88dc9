# Cross-compiling for arm64 (aarch64-linux-gnu) against a sysroot of Debian's arm64 packages
# (scripts/cross-arm64.sh makes it and passes MT_ARM64_SYSROOT). Tests run under qemu-aarch64
# through CMAKE_CROSSCOMPILING_EMULATOR, so ctest runs them as it runs native ones.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
if(NOT MT_ARM64_SYSROOT)
  set(MT_ARM64_SYSROOT $ENV{MT_ARM64_SYSROOT})
endif()
# CMake's compiler checks configure projects of their own: hand them the sysroot too.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES MT_ARM64_SYSROOT)
if(NOT MT_ARM64_SYSROOT OR NOT EXISTS ${MT_ARM64_SYSROOT}/usr/include)
  message(FATAL_ERROR "MT_ARM64_SYSROOT: the arm64 sysroot (scripts/cross-arm64.sh sysroot) "
                      "is not set or not there: '${MT_ARM64_SYSROOT}'")
endif()
set(CMAKE_SYSROOT ${MT_ARM64_SYSROOT})
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
set(CMAKE_FIND_ROOT_PATH ${MT_ARM64_SYSROOT})
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
# pkg-config reads the sysroot's .pc files and prefixes their paths with it.
set(ENV{PKG_CONFIG_SYSROOT_DIR} ${MT_ARM64_SYSROOT})
set(ENV{PKG_CONFIG_LIBDIR}
    ${MT_ARM64_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${MT_ARM64_SYSROOT}/usr/share/pkgconfig)
# The libraries' own dependencies (libtorch's) are found in the sysroot at link time.
set(CMAKE_EXE_LINKER_FLAGS_INIT "-Wl,-rpath-link,${MT_ARM64_SYSROOT}/usr/lib/aarch64-linux-gnu")
set(CMAKE_SHARED_LINKER_FLAGS_INIT "-Wl,-rpath-link,${MT_ARM64_SYSROOT}/usr/lib/aarch64-linux-gnu")
set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64;-L;${MT_ARM64_SYSROOT})
# Debian's multiarch library folder, which GNUInstallDirs picks only when not cross-compiling.
set(CMAKE_INSTALL_LIBDIR lib/aarch64-linux-gnu CACHE PATH "object code libraries (lib/aarch64-linux-gnu: Debian's)")
