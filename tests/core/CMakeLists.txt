mt_add_gtest(core_test SOURCES core_test.cpp LIBS mt::core LABELS unit)
