#include "facekit_test_util.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>

namespace mt::facekit::testing {

std::string shared_dir() {
  static const std::string dir = [] {
    auto found = find_facekit_dir("");
    return found ? *found : std::string();
  }();
  return dir;
}

const FaceModel* shared_model(Topology topology) {
  static std::mutex mu;
  static std::map<Topology, std::unique_ptr<FaceModel>> cache;
  std::lock_guard lock(mu);
  auto& slot = cache[topology];
  if (!slot && !shared_dir().empty()) {
    auto model = FaceModel::load(shared_dir(), topology);
    if (!model) throw std::runtime_error("loading the shared model: " + model.error().to_string());
    slot = std::make_unique<FaceModel>(std::move(*model));
  }
  return slot.get();
}

TempDir::TempDir() {
  std::string tmpl = (std::filesystem::temp_directory_path() / "mt_facekit_XXXXXX").string();
  if (::mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
  path_ = tmpl;
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  if (!out) throw std::runtime_error("cannot write " + path);
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

namespace {

std::string obj_text(const std::vector<double>& positions, bool faces) {
  std::ostringstream out;
  out.precision(17);
  out << "# fake ICT FaceKit shape\nmtllib none.mtl\n";
  for (std::size_t i = 0; i < positions.size(); i += 3)
    out << "v " << positions[i] << " " << positions[i + 1] << " " << positions[i + 2] << "\n";
  out << "vt 0.5 0.5\n";
  if (faces) {
    // 6 columns × 5 rows; quad (r, c) = vertices r*6+c, r*6+c+1, (r+1)*6+c+1, (r+1)*6+c.
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 5; ++c) {
        const int a = r * 6 + c + 1;  // 1-based
        out << "f " << a << "/1 " << a + 1 << "/1 " << a + 7 << "/1 " << a + 6 << "/1\n";
      }
    }
  }
  return out.str();
}

}  // namespace

void write_shape_obj(const std::string& path, const std::vector<double>& positions) {
  write_text(path, obj_text(positions, false));
}

std::vector<float> FakeCheckout::expected_offset(const std::vector<double>& shape) const {
  std::vector<float> out;
  for (std::size_t i = 0; i < std::size_t{kFaceVertices} * 3; ++i)
    out.push_back(static_cast<float>((shape[i] - neutral[i]) * 10.0));
  return out;
}

std::vector<uint32_t> FakeCheckout::landmarks() {
  std::vector<uint32_t> lm;
  for (uint32_t i = 0; i < kLandmarkCount; ++i) lm.push_back(i % kNarrowVertices);
  return lm;
}

FakeCheckout write_fake_checkout(const std::string& dir) {
  FakeCheckout fc;
  for (uint32_t v = 0; v < FakeCheckout::kVertices; ++v) {
    fc.neutral.push_back(0.25 * (v % 6));
    fc.neutral.push_back(-0.25 * (v / 6));
    fc.neutral.push_back(0.5 + 0.25 * (v % 3));
  }
  const auto shape = [&](int seed) {
    std::vector<double> s = fc.neutral;
    for (std::size_t i = 0; i < s.size(); ++i)
      s[i] += 0.25 * ((static_cast<int>(i) * 7 + seed * 13) % 9 - 4);
    return s;
  };
  for (uint32_t k = 0; k < FakeCheckout::kIdentities; ++k)
    fc.identities.push_back(shape(static_cast<int>(k)));
  for (std::size_t j = 0; j < fc.names.size(); ++j)
    fc.expressions.push_back(shape(static_cast<int>(10 + j)));

  const std::string model = dir + "/FaceXModel";
  std::filesystem::create_directories(model);
  write_text(model + "/generic_neutral_mesh.obj", obj_text(fc.neutral, true));
  for (uint32_t k = 0; k < FakeCheckout::kIdentities; ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "/identity%03u.obj", k);
    write_shape_obj(model + name, fc.identities[k]);
  }
  for (std::size_t j = 0; j < fc.names.size(); ++j)
    write_shape_obj(model + "/" + fc.names[j] + ".obj", fc.expressions[j]);
  write_text(dir + "/LICENSE", "MIT License (fake, for the tests)\n");
  return fc;
}

}  // namespace mt::facekit::testing
