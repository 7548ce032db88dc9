// find_facekit_dir(): where the face-model folder is (contract in face_model.h).
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <system_error>

#include "mt/facekit/face_model.h"

#ifndef MT_SOURCE_DIR
#error "MT_SOURCE_DIR must name the source tree (set in sim/facekit/CMakeLists.txt)"
#endif

namespace mt::facekit {
namespace {

namespace fs = std::filesystem;

// Empty when `dir` holds manifest.json, otherwise why not.
std::string why_not(const std::string& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return "does not exist";
  if (!fs::is_directory(dir, ec)) return "is not a folder";
  if (!fs::is_regular_file(fs::path(dir) / "manifest.json", ec)) return "has no manifest.json";
  return {};
}

std::string canonical(const std::string& dir) {
  std::error_code ec;
  fs::path p = fs::weakly_canonical(fs::absolute(dir, ec), ec);
  return ec ? dir : p.string();
}

std::string exe_dir() {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : exe.parent_path().string();
}

}  // namespace

Expected<std::string> find_facekit_dir(const std::string& explicit_path) {
  if (!explicit_path.empty()) {
    const std::string why = why_not(explicit_path);
    if (!why.empty())
      return Error(Errc::kNotFound, "face-model folder " + explicit_path + " " + why);
    return canonical(explicit_path);
  }
  if (const char* env = std::getenv("MT_FACEKIT"); env != nullptr && *env != '\0') {
    const std::string why = why_not(env);
    if (!why.empty())
      return Error(Errc::kNotFound, "face-model folder MT_FACEKIT=" + std::string(env) + " " + why);
    return canonical(env);
  }
  std::string tried =
      "no face-model folder given (--facekit or config) and MT_FACEKIT unset; tried";
  std::vector<std::string> candidates = {std::string(MT_SOURCE_DIR) + "/../shared/facekit"};
  if (const std::string dir = exe_dir(); !dir.empty())
    candidates.push_back(dir + "/../../../shared/facekit");
  for (const auto& c : candidates) {
    const std::string why = why_not(c);
    if (why.empty()) return canonical(c);
    tried += " " + c + " (" + why + ");";
  }
  tried.back() = '.';
  return Error(Errc::kNotFound, tried);
}

}  // namespace mt::facekit
