find_package(nlohmann_json REQUIRED)
mt_add_gtest(dataset_test SOURCES dataset_test.cpp
             LIBS mt::talker mt::facekit nlohmann_json::nlohmann_json LABELS unit)
