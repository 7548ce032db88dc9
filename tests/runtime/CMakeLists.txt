# mt::runtime and mt::torchscript: loading (device model files and TorchScript files), meta
# validation, streaming versus whole-sequence parity, quantization accuracy. The models come
# from the tiny training recipe, made once by the test_models fixture into build-test-models/
# beside the build folders (shared by the normal and the sanitizer build; remade when
# training/ or the talker changes), with the int8 model's device model file.
find_package(nlohmann_json 3 REQUIRED)
set(MT_TEST_MODELS ${PROJECT_SOURCE_DIR}/build-test-models)
add_test(NAME make_test_models
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/make_test_models.sh ${MT_TEST_MODELS} $<TARGET_FILE:meshtalk-lab>)
set_tests_properties(make_test_models PROPERTIES FIXTURES_SETUP test_models LABELS "unit;integration"
                     TIMEOUT 900 RUN_SERIAL TRUE)

# mt::native (no libtorch): quick, and under the sanitizers in the test command.
mt_add_gtest(native_test
  SOURCES native_test.cpp
  LIBS mt::native
  LABELS unit)

# meta.json validation (mt::model_meta, no libtorch): every count bounded, no overflow.
mt_add_gtest(meta_test
  SOURCES meta_test.cpp
  LIBS mt::model_meta nlohmann_json::nlohmann_json
  LABELS unit)

mt_add_gtest(metrics_test
  SOURCES metrics_test.cpp
  LIBS mt::metrics
  LABELS unit)

# mt::align (pocketsphinx, no libtorch): forced phone alignment on pocketsphinx-testdata.
mt_add_gtest(align_test
  SOURCES align_test.cpp
  LIBS mt::align
  LABELS unit)

# Blendshape weights from meshes (mt::runtime, no libtorch): the talker's test split of the
# tiny dataset on the face model.
mt_add_gtest(blendshapes_test
  SOURCES blendshapes_test.cpp
  LIBS mt::runtime mt::facekit nlohmann_json::nlohmann_json
  LABELS unit
  FIXTURES test_models)
target_compile_definitions(blendshapes_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}")

mt_add_gtest(visemes_test
  SOURCES visemes_test.cpp
  LIBS mt::runtime mt::talker nlohmann_json::nlohmann_json
  LABELS unit
  FIXTURES test_models)
target_compile_definitions(visemes_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}")

# The device model file's animation against the reference the native build wrote (mt::runtime,
# no libtorch): the same face on x86 and, under qemu, on arm64.
mt_add_gtest(reference_test
  SOURCES reference_test.cpp
  LIBS mt::runtime mt::mesh mt::sim
  LABELS unit
  FIXTURES test_models)
target_compile_definitions(reference_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}")

mt_add_gtest(runtime_test
  SOURCES runtime_test.cpp
  LIBS mt::torchscript mt::facekit mt::sim nlohmann_json::nlohmann_json
  LABELS unit
  FIXTURES test_models TORCH)
target_compile_definitions(runtime_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}")

# The model commands of the CLI (animate, retarget, dub, eval, quantcheck, bench).
mt_add_gtest(runtime_cli_test
  SOURCES runtime_cli_test.cpp
  LIBS mt::torchscript mt::facekit mt::sim mt::talker nlohmann_json::nlohmann_json
  LABELS integration
  FIXTURES test_models
  RUN_SERIAL TORCH)
target_compile_definitions(runtime_cli_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}"
                           MT_SHIPPED_MODELS="${PROJECT_SOURCE_DIR}/models"
                           MESHTALK_LAB_BIN="$<TARGET_FILE:meshtalk-lab>")
add_dependencies(runtime_cli_test meshtalk-lab)
mt_slow_when_sanitized(make_test_models)

# meshtalk-lab eval-real (pocketsphinx alignment, the model through the streaming runtime, the
# lips measured on the phones) on the tiny models and dataset.
mt_add_gtest(eval_real_cli_test
  SOURCES eval_real_cli_test.cpp
  LIBS mt::metrics mt::facekit mt::talker nlohmann_json::nlohmann_json
  LABELS integration
  FIXTURES test_models
  RUN_SERIAL TORCH)
target_compile_definitions(eval_real_cli_test PRIVATE MT_TEST_MODELS="${MT_TEST_MODELS}"
                           MESHTALK_LAB_BIN="$<TARGET_FILE:meshtalk-lab>")
add_dependencies(eval_real_cli_test meshtalk-lab)
