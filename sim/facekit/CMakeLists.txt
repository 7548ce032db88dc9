# mt::facekit: the ICT FaceKit face model (DESIGN.md, "Face model and data"): loading and
# validating the face-model folder, composing faces, mesh files (OpenMesh), region masks
# derived from the blendshapes, and the importer from an original ICT-FaceKit checkout.
find_package(OpenMesh REQUIRED)
find_package(nlohmann_json REQUIRED)

add_library(mt_facekit STATIC
  src/compose.cpp
  src/face_model.cpp
  src/file_util.cpp
  src/import.cpp
  src/locate.cpp
  src/manifest.cpp
  src/mesh_io.cpp
  src/obj_reader.cpp
  src/ply_check.cpp
  src/region_masks.cpp)
add_library(mt::facekit ALIAS mt_facekit)
target_include_directories(mt_facekit PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_facekit PUBLIC mt::core
                      PRIVATE OpenMeshCore nlohmann_json::nlohmann_json mt::build_flags)
# The default face-model folder is ${MT_SOURCE_DIR}/../shared/facekit (find_facekit_dir).
set_source_files_properties(src/locate.cpp PROPERTIES
  COMPILE_DEFINITIONS "MT_SOURCE_DIR=\"${PROJECT_SOURCE_DIR}\"")
# compose() runs per frame: let the compiler vectorise its multiply-adds in every build type.
set_source_files_properties(src/compose.cpp PROPERTIES COMPILE_OPTIONS "-O3")
