# The dataset generator (dataset.h): speech + animation for a population, on disk.
find_package(nlohmann_json REQUIRED)
target_sources(mt_talker PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src/dataset.cpp)
target_link_libraries(mt_talker PRIVATE nlohmann_json::nlohmann_json)
