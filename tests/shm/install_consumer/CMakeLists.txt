# A project outside meshtalk-edge that uses the installed client (run by shm_install_test.cmake).
cmake_minimum_required(VERSION 3.25)
project(meshtalk_client_consumer LANGUAGES C)
find_package(MeshtalkClient 0.1 REQUIRED)
add_executable(consumer main.c)
set_target_properties(consumer PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(consumer PRIVATE -Wall -Wextra -Wpedantic -Werror)
target_link_libraries(consumer PRIVATE Meshtalk::client)
