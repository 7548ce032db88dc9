# inference/: mt::mel (log-mel front end, no libtorch) and, later, mt::runtime (the one
# target that includes libtorch). See ../shared/DESIGN.md, "Folders and targets".

# mt::mel: radix-2 real FFT, HTK mel filterbank, offline and streaming log-mel.
# Specification of the features: include/mt/inference/mel.h.
add_library(mt_mel STATIC
  src/fft.cpp
  src/mel.cpp)
add_library(mt::mel ALIAS mt_mel)
target_include_directories(mt_mel PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_mel PUBLIC mt::core PRIVATE mt::build_flags)

# mt::runtime (libtorch) goes below.
