# mt::hal: the AudioSource and Gpio interfaces, their shared front-door logic (validation,
# format conversion, debounce); mt::hal_alsa and mt::hal_gpiod: the real back ends.
pkg_check_modules(SOXR REQUIRED IMPORTED_TARGET soxr)
pkg_check_modules(ALSA REQUIRED IMPORTED_TARGET alsa)
pkg_check_modules(GPIOD REQUIRED IMPORTED_TARGET libgpiod)

add_library(mt_hal STATIC
  src/audio_source.cpp
  src/audio_convert.cpp)
add_library(mt::hal ALIAS mt_hal)
target_include_directories(mt_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_hal PUBLIC mt::core PRIVATE PkgConfig::SOXR mt::build_flags)

add_library(mt_hal_alsa STATIC alsa/alsa_source.cpp)
add_library(mt::hal_alsa ALIAS mt_hal_alsa)
target_include_directories(mt_hal_alsa PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/alsa/include)
target_link_libraries(mt_hal_alsa PUBLIC mt::hal PRIVATE PkgConfig::ALSA mt::build_flags)

# GPIO: interface sources join mt_hal, the libgpiod back end is mt_hal_gpiod.
include(${CMAKE_CURRENT_SOURCE_DIR}/gpio.cmake)
