# GPIO: the Gpio interface's front door (validation, active-low, debounce) joins mt::hal; the
# libgpiod 1.6 back end is mt::hal_gpiod.
target_sources(mt_hal PRIVATE ${CMAKE_CURRENT_LIST_DIR}/src/gpio.cpp)

add_library(mt_hal_gpiod STATIC ${CMAKE_CURRENT_LIST_DIR}/gpiod/gpiod_gpio.cpp)
add_library(mt::hal_gpiod ALIAS mt_hal_gpiod)
target_include_directories(mt_hal_gpiod PUBLIC ${CMAKE_CURRENT_LIST_DIR}/gpiod/include)
target_link_libraries(mt_hal_gpiod PUBLIC mt::hal PRIVATE PkgConfig::GPIOD mt::build_flags)
