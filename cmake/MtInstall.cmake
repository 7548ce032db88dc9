# Install rules and the CMake package config for libmeshtalk-client (filled in with the shm work).
