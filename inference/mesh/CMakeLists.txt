# mt::mesh: triangle-mesh files (OBJ, PLY) read as untrusted input and written exactly, through
# OpenMesh and our strict OBJ reader. Part of the device: meshtalkd reads its template with it,
# and the face model (sim/facekit, the lab) builds on its OBJ reader and file helpers
# (include/mt/mesh/detail/).
find_package(OpenMesh REQUIRED)

add_library(mt_mesh STATIC
  src/file_util.cpp
  src/mesh_io.cpp
  src/obj_reader.cpp
  src/ply_check.cpp)
add_library(mt::mesh ALIAS mt_mesh)
target_include_directories(mt_mesh PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mt_mesh PUBLIC mt::core PRIVATE OpenMeshCore mt::build_flags)
