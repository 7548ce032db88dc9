# meshtalk-lab: the lab's tool (main.cpp): the research commands (dataset, facekit, render,
# animate, retarget, dub, eval, eval-real, quantcheck, model, blendshapes, visemes, bench --model) and the device tool's
# commands (mt::cli, firmware-host/cli/), with the synthetic talker as a microphone.
find_package(OpenMesh REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
add_executable(meshtalk-lab
  main.cpp
  cmd_animate.cpp
  cmd_bench_model.cpp
  cmd_blendshapes.cpp
  cmd_dataset.cpp
  cmd_eval.cpp
  cmd_eval_real.cpp
  cmd_facekit.cpp
  cmd_model.cpp
  cmd_render.cpp
  cmd_visemes.cpp
  lab_commands.cpp
  model_io.cpp
  mouth_plot.cpp)
target_link_libraries(meshtalk-lab PRIVATE mt::cli mt::shm Meshtalk::client mt::core OpenMeshCore
                      mt::sim mt::mesh mt::facekit mt::render mt::talker mt::torchscript mt::metrics
                      mt::mel nlohmann_json::nlohmann_json mt::hostcommon mt::talker_source
                      mt::align mt::build_flags)

# The template the shipped models in models/ animate and the expression shapes the blendshape
# solver fits, written from the face model by the lab command beside them (meshtalkd's
# defaults: template.ply and expressions.bin in the model's folder), with the face model's
# license. Generated, never committed (git-ignored): it is ICT FaceKit's data.
set(MT_FACEKIT_DIR ${PROJECT_SOURCE_DIR}/../shared/facekit)
if(EXISTS ${MT_FACEKIT_DIR}/manifest.json)
  add_custom_command(
    OUTPUT ${PROJECT_SOURCE_DIR}/models/template.ply ${PROJECT_SOURCE_DIR}/models/expressions.bin
           ${PROJECT_SOURCE_DIR}/models/LICENSE.facekit
    COMMAND meshtalk-lab facekit template --facekit ${MT_FACEKIT_DIR}
            --out ${PROJECT_SOURCE_DIR}/models/template.ply
    DEPENDS meshtalk-lab ${MT_FACEKIT_DIR}/neutral.obj ${MT_FACEKIT_DIR}/manifest.json
    COMMENT "Writing models/template.ply and expressions.bin from the face model"
    VERBATIM)
  add_custom_target(default_template ALL
    DEPENDS ${PROJECT_SOURCE_DIR}/models/template.ply)
else()
  message(STATUS "No face model at ${MT_FACEKIT_DIR}: models/template.ply is not written "
                 "(meshtalkd then needs --template)")
endif()
