// Shared helpers of the facekit tests: the shared model (loaded once per process), temporary
// folders, and a tiny ICT-FaceKit-like checkout written by the tests themselves.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mt/facekit/face_model.h"

namespace mt::facekit::testing {

// ../shared/facekit (via find_facekit_dir("")), or "" when it is absent.
std::string shared_dir();
// The shared model with `topology`, loaded once; nullptr when the folder is absent.
const FaceModel* shared_model(Topology topology = Topology::kNarrow);

// A fresh folder under the system temp dir, removed (recursively) on destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  std::string file(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

void write_text(const std::string& path, const std::string& text);
std::string read_text(const std::string& path);

// A tiny ICT-like checkout: CHECKOUT/FaceXModel/ with a 6 × 5 vertex grid (30 vertices, 20
// quads, written with vt references "f a/a b/b ..."), identity000..identity002.obj and one OBJ
// per expression name, plus CHECKOUT/LICENSE. All coordinates are multiples of 1/4 (cm), so
// every offset × 10 is exact in float and double.
struct FakeCheckout {
  static constexpr uint32_t kVertices = 30;
  static constexpr uint32_t kIdentities = 3;
  static constexpr uint32_t kFaceVertices = 20;    // 11 quads lie within them
  static constexpr uint32_t kNarrowVertices = 12;  // rows 0-1: the 5 quads of row 0
  std::vector<std::string> names = {"browDown_L", "eyeBlink_L", "jawOpen", "mouthClose"};
  // Source positions in cm (V×3): neutral and each shape.
  std::vector<double> neutral;
  std::vector<std::vector<double>> identities, expressions;
  // Expected offsets in mm: (shape − neutral) × 10, first kFaceVertices vertices.
  std::vector<float> expected_offset(const std::vector<double>& shape) const;
  // 68 landmarks, all < kNarrowVertices.
  static std::vector<uint32_t> landmarks();
};

// Writes the checkout into `dir` and returns its description.
FakeCheckout write_fake_checkout(const std::string& dir);
// Writes one OBJ of `positions` (V×3) with no faces.
void write_shape_obj(const std::string& path, const std::vector<double>& positions);

}  // namespace mt::facekit::testing
