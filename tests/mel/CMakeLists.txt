mt_add_gtest(mel_test
  SOURCES fft_test.cpp filterbank_test.cpp settings_test.cpp offline_test.cpp streaming_test.cpp
  LIBS mt::mel
  LABELS unit)

# Per-frame cost of the streaming front end: build/bin/mel_bench.
find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(mel_bench mel_bench.cpp)
  target_link_libraries(mel_bench PRIVATE mt::mel benchmark::benchmark mt::build_flags)
else()
  message(STATUS "Google Benchmark not found: mel_bench is not built")
endif()
