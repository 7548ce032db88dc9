# inference/: mt::mel (log-mel front end), mt::metrics, mt::native (the int8 steps),
# mt::model_meta (meta.json), mt::runtime (models and the Animator) — none of them with
# libtorch — and mt::torchscript, the one target that includes libtorch (TorchScript files, for
# the lab and the tests). See ../shared/DESIGN.md, "Folders and targets".

# mt::mesh (mesh/): OBJ and PLY mesh files, the templates a model animates.
add_subdirectory(mesh)

# mt::mel: radix-2 real FFT, HTK mel filterbank, offline and streaming log-mel.
# Specification of the features: include/mt/inference/mel.h.
add_library(mt_mel STATIC
  src/fft.cpp
  src/mel.cpp)
add_library(mt::mel ALIAS mt_mel)
target_include_directories(mt_mel PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_mel PUBLIC mt::core PRIVATE mt::build_flags)

# mt::metrics: evaluation metrics (lip error, vertex error, upper-face motion, blinks), as
# training/eval.py computes them. No libtorch: the daemon's tests use it too.
add_library(mt_metrics STATIC src/metrics.cpp)
add_library(mt::metrics ALIAS mt_metrics)
target_include_directories(mt_metrics PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_metrics PRIVATE mt::build_flags)

# mt::native: the native kernels of the runtime (no libtorch): int8 matrices and their
# matrix-vector products, the audio encoder's, context model's and decoder's steps, on weights
# that mt::runtime reads from a device model file (or mt::torchscript from a TorchScript file). Its own target so that its tests are quick
# (and run under the sanitizers). Headers in src/: only mt::runtime, mt::torchscript and their tests use them.
add_library(mt_native STATIC
  src/context_heads.cpp
  src/int8_matrix.cpp
  src/native_audio.cpp
  src/native_decoder.cpp)
add_library(mt::native ALIAS mt_native)
target_include_directories(mt_native PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src
                           ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_native PRIVATE mt::build_flags)
# The inner loops want the vectoriser at full strength.
target_compile_options(mt_native PRIVATE -O3)

# mt::model_meta: meta.json parsing and validation (src/meta.cpp, declared in model.h). No
# libtorch, so that its tests (tests/runtime/meta_test.cpp) are quick and run under the
# sanitizers; mt::runtime links it.
find_package(nlohmann_json 3 REQUIRED)
add_library(mt_model_meta STATIC src/meta.cpp)
add_library(mt::model_meta ALIAS mt_model_meta)
target_include_directories(mt_model_meta PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_model_meta PUBLIC mt::mel mt::core
                      PRIVATE nlohmann_json::nlohmann_json mt::build_flags)

# mt::runtime: Model (device model files natively; TorchScript files through the loader
# mt::torchscript registers), the per-frame steps on the native kernels, the whole-sequence
# loops, the streaming Animator, and blendshape weights solved from its meshes (blendshapes.h,
# arkit.h) with the visemes fitted to them (visemes.h). No libtorch: what meshtalkd links.
add_library(mt_runtime STATIC
  src/animator.cpp
  src/arkit.cpp
  src/blendshapes.cpp
  src/gumbel.cpp
  src/model.cpp
  src/native_backend.cpp
  src/native_file.cpp
  src/native_steps.cpp
  src/native_weights.cpp
  src/visemes.cpp)
add_library(mt::runtime ALIAS mt_runtime)
target_include_directories(mt_runtime PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_runtime PUBLIC mt::model_meta mt::mel mt::core PRIVATE mt::native
                      nlohmann_json::nlohmann_json mt::build_flags)
# The solver's per-frame loops want the vectoriser at full strength, like mt::native's.
set_source_files_properties(src/blendshapes.cpp PROPERTIES COMPILE_OPTIONS -O3)

# mt::torchscript: the one target that includes libtorch (src/torch_*.cpp, one job each, see
# src/torch_module.h; each compiles slowly, keep them few): TorchScript files with the quantized
# engine choice, their steps (TorchScript or native, chosen at load), the sequence methods, and
# device model files made from them. Binaries that link it call enable_torchscript(). Only
# with the lab: the device part alone needs no libtorch.
if(NOT MT_LAB)
  return()
endif()
find_package(Torch REQUIRED)
# libtorch's headers are not warning-clean under -Wall -Wextra -Werror: mark them system.
get_target_property(mt_torch_includes torch INTERFACE_INCLUDE_DIRECTORIES)
set_target_properties(torch PROPERTIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${mt_torch_includes}")
add_library(mt_torchscript STATIC
  src/torch_device.cpp
  src/torch_load.cpp
  src/torch_weights.cpp
  src/torch_steps.cpp
  src/torch_sequence.cpp)
add_library(mt::torchscript ALIAS mt_torchscript)
target_include_directories(mt_torchscript PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_torchscript PUBLIC mt::runtime PRIVATE mt::native torch ${CMAKE_DL_LIBS}
                      nlohmann_json::nlohmann_json mt::build_flags)
