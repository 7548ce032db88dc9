# read_frame built against an installed libmeshtalk-client-dev with find_package (scripts/package.sh).
cmake_minimum_required(VERSION 3.25)
project(meshtalk_package_consumer LANGUAGES C)
find_package(MeshtalkClient 0.1 REQUIRED)
add_executable(read_frame read_frame.c)
set_target_properties(read_frame PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(read_frame PRIVATE -Wall -Wextra -Wpedantic -Werror)
target_link_libraries(read_frame PRIVATE Meshtalk::client m)
