# mt::core: status/error types, logging, clocks, POSIX helpers, JSON output, statistics.
add_library(mt_core STATIC
  src/clock.cpp
  src/error.cpp
  src/json.cpp
  src/log.cpp
  src/posix.cpp
  src/sha256.cpp
  src/stats.cpp)
add_library(mt::core ALIAS mt_core)
target_include_directories(mt_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_core PUBLIC Threads::Threads PRIVATE mt::build_flags)

# <mt/core/version.h>: the project's version (project() in the top CMakeLists.txt), for --version.
configure_file(include/mt/core/version.h.in ${CMAKE_CURRENT_BINARY_DIR}/include/mt/core/version.h @ONLY)
target_include_directories(mt_core PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/include)
