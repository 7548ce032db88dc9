# mt::facekit: the ICT FaceKit face model (DESIGN.md, "Face model and data"): loading and
# validating the face-model folder, composing faces, region masks derived from the
# blendshapes, and the importer from an original ICT-FaceKit checkout. Mesh files are
# mt::mesh's (inference/mesh/), whose OBJ reader it uses.
find_package(nlohmann_json REQUIRED)

add_library(mt_facekit STATIC
  src/compose.cpp
  src/face_model.cpp
  src/import.cpp
  src/locate.cpp
  src/manifest.cpp
  src/region_masks.cpp)
add_library(mt::facekit ALIAS mt_facekit)
target_include_directories(mt_facekit PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# mt::runtime for mt/inference/arkit.h alone: the face model's shape names, one table.
target_link_libraries(mt_facekit PUBLIC mt::mesh mt::core
                      PRIVATE mt::runtime nlohmann_json::nlohmann_json mt::build_flags)
# The default face-model folder is ${MT_SOURCE_DIR}/../shared/facekit (find_facekit_dir).
set_source_files_properties(src/locate.cpp PROPERTIES
  COMPILE_DEFINITIONS "MT_SOURCE_DIR=\"${PROJECT_SOURCE_DIR}\"")
# compose() runs per frame: let the compiler vectorise its multiply-adds in every build type.
set_source_files_properties(src/compose.cpp PROPERTIES COMPILE_OPTIONS "-O3")
