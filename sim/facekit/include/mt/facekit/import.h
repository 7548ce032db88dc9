// Builds a face-model folder (the format of ../shared/facekit, see its README.md and
// manifest.json) from an original ICT-FaceKit checkout (USC ICT Vision and Graphics Lab,
// MIT license). The `meshtalk-lab facekit import` command's core.
//
// Input: CHECKOUT/FaceXModel/ (or CHECKOUT itself when it is that folder) holding
//   generic_neutral_mesh.obj            the neutral head, 26,719 vertices in the original
//   identity000.obj ... identityK-1.obj identity shapes (K = ImportOptions::identity_count)
//   <name>.obj per expression name      ARKit-style blendshapes ("browDown_L.obj", ...)
// every one a full head with the neutral's vertex count and order (centimetres).
//
// Output in `out_dir` (created; existing files of these names replaced):
//   neutral.obj      the first N vertices (N = face_vertices), in mm, printed with
//                    max_digits10 digits so that they read back as the same floats; the
//                    polygons whose vertices all lie in them, 1-based, the narrow-face ones
//                    (all vertices < narrow_vertices) first, each group in source order
//   identities.f32   [K, N, 3] float32 LE: (identity_k − neutral) × scale, first N vertices
//   expressions.f32  [J, N, 3] float32 LE: (expression_j − neutral) × scale
//   expressions.txt  the J names, one per line, in expressions.f32 order
//   manifest.json    the shared manifest's keys; landmarks68 from ImportOptions::landmarks
//   README.md        what the folder is and how it was made
//   LICENSE          copied from CHECKOUT/LICENSE when there is one (the README says so)
// Offsets are computed in double from the parsed text and rounded once to float.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "mt/core/error.h"
#include "mt/facekit/face_model.h"

namespace mt::facekit {

struct ImportOptions {
  uint32_t face_vertices = 9409;    // N: the face area is the source's first N vertices
  uint32_t narrow_vertices = 6706;  // the narrow face: the first M ≤ N of them
  uint32_t identity_count = 100;    // identity000.obj ... identity099.obj
  // Expression files to read, in output order; empty: the 53 of ICT FaceKit
  // (mt/inference/arkit.h, kFaceKitShapeNames).
  std::vector<std::string> expression_names;
  double scale = 10.0;  // source unit → mm (ICT FaceKit is in centimetres)
  // Required: the 68 Multi-PIE landmark vertex indices, each < narrow_vertices (the
  // original checkout has none in this form; read_landmarks() takes them from a file).
  std::vector<uint32_t> landmarks;
  // Called before each file is read: done files so far, total files, the file's path.
  // Runs on the calling thread. May be empty.
  std::function<void(std::size_t done, std::size_t total, const std::string& path)> progress;
};

// 68 landmark indices from `path`: a face-model manifest.json (landmarks68.indices, e.g.
// ../shared/facekit/manifest.json) or a text file of 68 whitespace- or comma-separated
// integers. kNotFound / kCorrupt naming the file and the offending entry.
Expected<std::vector<uint32_t>> read_landmarks(const std::string& path);

// Reads the checkout and writes the folder (see the top of this file). Errors name the file:
// kNotFound for a missing OBJ; kCorrupt for a shape whose vertex count differs from the
// neutral's ("identity003.obj: 26718 vertices, generic_neutral_mesh.obj has 26719") or has
// fewer than N vertices, or a malformed OBJ; kInvalidArgument for options out of range
// (N = 0, narrow > N, not 68 landmarks or one ≥ narrow_vertices, no identities, a name
// that is not a plain file name); kIo when the output cannot be written. On failure,
// `out_dir` may hold some of the files.
Status import_ict_facekit(const std::string& checkout, const std::string& out_dir,
                          const ImportOptions& options);

}  // namespace mt::facekit
