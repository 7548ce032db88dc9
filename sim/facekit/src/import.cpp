#include "mt/facekit/import.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <system_error>

#include "manifest.h"
#include "mt/inference/arkit.h"
#include "mt/mesh/detail/file_util.h"
#include "mt/mesh/detail/obj_reader.h"

namespace mt::facekit {

// The whole-file helpers and the OBJ reader of mt::mesh (mt/mesh/detail/).
namespace detail {
using namespace ::mt::mesh::detail;  // NOLINT
}  // namespace detail

namespace {

namespace fs = std::filesystem;
using detail::join;

constexpr const char* kNeutralSource = "generic_neutral_mesh.obj";

Error invalid(const std::string& what) {
  return Error(Errc::kInvalidArgument, "facekit import: " + what);
}

// The folder holding the OBJ files: CHECKOUT/FaceXModel, or CHECKOUT itself.
Expected<std::string> model_folder(const std::string& checkout) {
  std::error_code ec;
  if (!fs::is_directory(checkout, ec)) return Error(Errc::kNotFound, checkout + ": no such folder");
  const std::string sub = join(checkout, "FaceXModel");
  if (fs::is_regular_file(join(sub, kNeutralSource), ec)) return sub;
  if (fs::is_regular_file(join(checkout, kNeutralSource), ec)) return checkout;
  return Error(Errc::kNotFound, checkout + ": neither FaceXModel/" + kNeutralSource + " nor " +
                                    kNeutralSource +
                                    " is there (is this an ICT-FaceKit checkout?)");
}

bool plain_file_name(const std::string& name) {
  return !name.empty() && name.find('/') == std::string::npos && name != "." && name != "..";
}

// Shortest text that reads back (std::from_chars, strtof) as exactly `v`.
void append_float(std::string* out, float v) {
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  (void)ec;  // 32 bytes always suffice for a float
  out->append(buf, end);
}

std::string neutral_obj_text(const std::vector<float>& positions,
                             const std::vector<std::vector<uint32_t>>& polygons) {
  std::string text = "# ICT FaceKit generic neutral mesh, face area, millimetres\n";
  text.reserve(positions.size() * 12 + polygons.size() * 24);
  for (std::size_t i = 0; i < positions.size(); i += 3) {
    text += "v ";
    append_float(&text, positions[i]);
    text += ' ';
    append_float(&text, positions[i + 1]);
    text += ' ';
    append_float(&text, positions[i + 2]);
    text += '\n';
  }
  for (const auto& poly : polygons) {
    text += 'f';
    for (uint32_t idx : poly) {
      text += ' ';
      text += std::to_string(idx + 1);
    }
    text += '\n';
  }
  return text;
}

std::string readme_text(const std::string& source_dir, const detail::Manifest& m, bool license) {
  return "# ICT FaceKit, face area, as compact arrays\n\n"
         "Made by `meshtalk-lab facekit import` from " +
         source_dir +
         " (ICT FaceKit morphable face model, USC Institute for Creative Technologies, Vision "
         "and Graphics Lab; MIT license" +
         (license ? ", see LICENSE" : "; the checkout had no LICENSE file to copy") +
         ").\nOnly the face area is kept (vertices 0.." + std::to_string(m.vertices - 1) +
         " of the full head; the first " + std::to_string(m.narrow_vertices) +
         " form the narrow face), converted to millimetres.\n\n"
         "| file | content |\n|---|---|\n"
         "| neutral.obj | the generic neutral face: " +
         std::to_string(m.vertices) + " vertices, " + std::to_string(m.polygons) +
         " polygons, the " + std::to_string(m.narrow_polygons) +
         " of the narrow face first |\n"
         "| identities.f32 | " +
         std::to_string(m.identities.count) + " x " + std::to_string(m.vertices) +
         " x 3 float32 (little-endian) identity-mode offsets from neutral |\n"
         "| expressions.f32 | " +
         std::to_string(m.expressions.count) + " x " + std::to_string(m.vertices) +
         " x 3 float32 blendshape offsets at weight 1 |\n"
         "| expressions.txt | the blendshape names, in the order of expressions.f32 |\n"
         "| manifest.json | sizes, units, landmark indices (Multi-PIE 68: 48..67 lips, 36..47 "
         "eyes, 17..26 brows) |\n\n"
         "A face: `neutral + sum_k c_k * identities[k]` with `c_k ~ N(0, 1)`.\n"
         "A posed face: that face `+ sum_j w_j * expressions[j]`, `w_j in [0, 1]`.\n";
}

}  // namespace

Expected<std::vector<uint32_t>> read_landmarks(const std::string& path) {
  auto text = detail::read_text_file(path);
  if (!text) return text.error();
  const auto first = text->find_first_not_of(" \t\r\n");
  if (first != std::string::npos && (*text)[first] == '{') {
    using nlohmann::json;
    const json root = json::parse(*text, nullptr, /*allow_exceptions=*/false);
    if (root.is_discarded()) return Error(Errc::kCorrupt, path + ": not valid JSON");
    const auto lm = root.find("landmarks68");
    if (lm == root.end() || !lm->is_object() || !lm->contains("indices") ||
        !(*lm)["indices"].is_array())
      return Error(Errc::kCorrupt, path + ": no landmarks68.indices array");
    std::vector<uint32_t> out;
    const json& a = (*lm)["indices"];
    for (std::size_t i = 0; i < a.size(); ++i) {
      if (!a[i].is_number_unsigned() || a[i].get<uint64_t>() > UINT32_MAX)
        return Error(Errc::kCorrupt, path + ": landmarks68.indices[" + std::to_string(i) + "] is " +
                                         a[i].dump() + ", not a vertex index");
      out.push_back(static_cast<uint32_t>(a[i].get<uint64_t>()));
    }
    if (out.size() != kLandmarkCount)
      return Error(Errc::kCorrupt, path + ": " + std::to_string(out.size()) +
                                       " landmarks, expected " + std::to_string(kLandmarkCount));
    return out;
  }
  std::vector<uint32_t> out;
  std::size_t pos = 0;
  while (pos < text->size()) {
    pos = text->find_first_not_of(" \t\r\n,", pos);
    if (pos == std::string::npos) break;
    const std::size_t end = std::min(text->find_first_of(" \t\r\n,", pos), text->size());
    uint32_t value = 0;
    const char* b = text->data() + pos;
    const char* e = text->data() + end;
    const auto [p, ec] = std::from_chars(b, e, value);
    if (ec != std::errc() || p != e)
      return Error(Errc::kCorrupt, path + ": entry " + std::to_string(out.size()) + " is '" +
                                       std::string(b, e) + "', not a vertex index");
    out.push_back(value);
    pos = end;
  }
  if (out.size() != kLandmarkCount)
    return Error(Errc::kCorrupt, path + ": " + std::to_string(out.size()) +
                                     " landmarks, expected " + std::to_string(kLandmarkCount));
  return out;
}

Status import_ict_facekit(const std::string& checkout, const std::string& out_dir,
                          const ImportOptions& options) {
  const uint32_t n = options.face_vertices;
  if (n == 0) return invalid("--vertices must be at least 1");
  if (options.narrow_vertices == 0 || options.narrow_vertices > n)
    return invalid("narrow-face vertices " + std::to_string(options.narrow_vertices) +
                   " must be in [1, " + std::to_string(n) + "]");
  if (options.identity_count == 0) return invalid("identity count must be at least 1");
  if (!(options.scale > 0.0) || !std::isfinite(options.scale))
    return invalid("scale must be a positive number");
  if (options.landmarks.size() != kLandmarkCount)
    return invalid(std::to_string(options.landmarks.size()) + " landmark indices given, " +
                   std::to_string(kLandmarkCount) + " needed (--landmarks FILE)");
  for (std::size_t i = 0; i < kLandmarkCount; ++i) {
    if (options.landmarks[i] >= options.narrow_vertices)
      return invalid("landmark " + std::to_string(i) + " = " +
                     std::to_string(options.landmarks[i]) + " is not below the " +
                     std::to_string(options.narrow_vertices) + " narrow-face vertices");
  }
  std::vector<std::string> names = options.expression_names;
  if (names.empty())
    names.assign(inference::kFaceKitShapeNames.begin(), inference::kFaceKitShapeNames.end());
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (!plain_file_name(names[i]))
      return invalid("expression name '" + names[i] + "' is not a plain file name");
    if (std::find(names.begin(), names.begin() + static_cast<std::ptrdiff_t>(i), names[i]) !=
        names.begin() + static_cast<std::ptrdiff_t>(i))
      return invalid("expression name '" + names[i] + "' given twice");
  }

  auto folder = model_folder(checkout);
  if (!folder) return folder.error();
  const std::size_t total = 1 + options.identity_count + names.size();
  std::size_t done = 0;
  const auto report = [&](const std::string& path) {
    if (options.progress) options.progress(done, total, path);
    ++done;
  };

  // Neutral: the first N vertices, and the polygons among them, narrow-face ones first.
  const std::string neutral_path = join(*folder, kNeutralSource);
  report(neutral_path);
  auto neutral = detail::read_obj<double>(neutral_path, true);
  if (!neutral) return neutral.error();
  const std::size_t head_v = neutral->vertex_count();
  if (head_v < n) {
    return Error(Errc::kCorrupt, neutral_path + ": " + std::to_string(head_v) +
                                     " vertices, fewer than the " + std::to_string(n) +
                                     " of the face area (--vertices)");
  }
  std::vector<float> neutral_mm(std::size_t{n} * 3);
  for (std::size_t i = 0; i < neutral_mm.size(); ++i)
    neutral_mm[i] = static_cast<float>(neutral->positions[i] * options.scale);
  std::vector<std::vector<uint32_t>> narrow_polys, other_polys;
  for (std::size_t p = 0; p < neutral->polygon_count(); ++p) {
    std::vector<uint32_t> poly(neutral->indices.begin() + neutral->offsets[p],
                               neutral->indices.begin() + neutral->offsets[p + 1]);
    const uint32_t top = *std::max_element(poly.begin(), poly.end());
    if (top < options.narrow_vertices) {
      narrow_polys.push_back(std::move(poly));
    } else if (top < n) {
      other_polys.push_back(std::move(poly));
    }
  }
  if (narrow_polys.empty())
    return Error(Errc::kCorrupt, neutral_path + ": no polygon lies within the first " +
                                     std::to_string(options.narrow_vertices) + " vertices");

  // Offsets of every shape from neutral, first N vertices, in mm.
  const auto offsets = [&](const std::string& file, std::vector<float>* out) -> Status {
    const std::string path = join(*folder, file);
    report(path);
    auto shape = detail::read_obj<double>(path, false);
    if (!shape) return shape.error();
    if (shape->vertex_count() != head_v) {
      return Error(Errc::kCorrupt, path + ": " + std::to_string(shape->vertex_count()) +
                                       " vertices, " + kNeutralSource + " has " +
                                       std::to_string(head_v) +
                                       " (every shape must share its topology)");
    }
    for (std::size_t i = 0; i < std::size_t{n} * 3; ++i)
      out->push_back(
          static_cast<float>((shape->positions[i] - neutral->positions[i]) * options.scale));
    return Status::Ok();
  };
  std::vector<float> identities, expressions;
  identities.reserve(std::size_t{options.identity_count} * n * 3);
  for (uint32_t k = 0; k < options.identity_count; ++k) {
    char file[32];
    std::snprintf(file, sizeof file, "identity%03u.obj", k);
    MT_RETURN_IF_ERROR(offsets(file, &identities));
  }
  expressions.reserve(names.size() * n * 3);
  for (const auto& name : names) MT_RETURN_IF_ERROR(offsets(name + ".obj", &expressions));

  // Write the folder.
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec || !fs::is_directory(out_dir, ec))
    return Error(Errc::kIo, out_dir + ": cannot create the output folder" +
                                (ec ? ": " + ec.message() : std::string()));
  detail::Manifest m;
  m.source = "ICT-FaceKit (USC ICT Vision and Graphics Lab), MIT license, see LICENSE";
  m.vertices = n;
  m.polygons = static_cast<uint32_t>(narrow_polys.size() + other_polys.size());
  m.narrow_vertices = options.narrow_vertices;
  m.narrow_polygons = static_cast<uint32_t>(narrow_polys.size());
  m.neutral_file = "neutral.obj";
  m.names_file = "expressions.txt";
  m.identities = {"identities.f32", options.identity_count};
  m.expressions = {"expressions.f32", static_cast<uint32_t>(names.size())};
  std::copy(options.landmarks.begin(), options.landmarks.end(), m.landmarks.begin());

  narrow_polys.insert(narrow_polys.end(), std::make_move_iterator(other_polys.begin()),
                      std::make_move_iterator(other_polys.end()));
  MT_RETURN_IF_ERROR(
      detail::write_file(join(out_dir, "neutral.obj"), neutral_obj_text(neutral_mm, narrow_polys)));
  MT_RETURN_IF_ERROR(
      detail::write_file(join(out_dir, "identities.f32"), detail::f32_bytes(identities)));
  MT_RETURN_IF_ERROR(
      detail::write_file(join(out_dir, "expressions.f32"), detail::f32_bytes(expressions)));
  std::string names_text;
  for (const auto& name : names) names_text += name + "\n";
  MT_RETURN_IF_ERROR(detail::write_file(join(out_dir, "expressions.txt"), names_text));
  MT_RETURN_IF_ERROR(detail::write_file(join(out_dir, "manifest.json"), detail::manifest_json(m)));

  // The checkout's LICENSE (MIT): beside FaceXModel/, whichever folder was given.
  std::string license = join(checkout, "LICENSE");
  if (!fs::is_regular_file(license, ec)) license = join(*folder, "../LICENSE");
  const bool has_license = fs::is_regular_file(license, ec);
  if (has_license) {
    auto text = detail::read_text_file(license);
    if (!text) return text.error();
    MT_RETURN_IF_ERROR(detail::write_file(join(out_dir, "LICENSE"), *text));
  }
  return detail::write_file(join(out_dir, "README.md"), readme_text(checkout, m, has_license));
}

}  // namespace mt::facekit
