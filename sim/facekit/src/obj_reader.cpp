#include "obj_reader.h"

#include <charconv>
#include <limits>
#include <string_view>

#include "file_util.h"

namespace mt::facekit::detail {
namespace {

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r'; }

// Next whitespace-separated token of `line` from `pos`; empty at the end.
std::string_view next_token(std::string_view line, std::size_t* pos) {
  std::size_t b = *pos;
  while (b < line.size() && is_space(line[b])) ++b;
  std::size_t e = b;
  while (e < line.size() && !is_space(line[e])) ++e;
  *pos = e;
  return line.substr(b, e - b);
}

Error corrupt(const std::string& path, std::size_t line_no, const std::string& what) {
  return make_error(Errc::kCorrupt, path + ":" + std::to_string(line_no) + ": " + what);
}

}  // namespace

template <typename T>
Expected<ObjData<T>> read_obj(const std::string& path, bool faces) {
  auto text = read_text_file(path);
  if (!text) return text.error();
  const std::string_view all(*text);
  ObjData<T> obj;
  obj.positions.reserve(all.size() / 24);  // ~"v x y z\n" per 24+ bytes
  std::size_t line_no = 0;
  std::size_t start = 0;
  while (start < all.size()) {
    std::size_t end = all.find('\n', start);
    if (end == std::string_view::npos) end = all.size();
    const std::string_view line = all.substr(start, end - start);
    start = end + 1;
    ++line_no;
    std::size_t pos = 0;
    const std::string_view key = next_token(line, &pos);
    if (key == "v") {
      for (int axis = 0; axis < 3; ++axis) {
        std::string_view tok = next_token(line, &pos);
        if (tok.size() > 1 && tok[0] == '+') tok.remove_prefix(1);  // from_chars rejects '+'
        T value{};
        const auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), value);
        if (tok.empty() || ec != std::errc() || p != tok.data() + tok.size()) {
          return corrupt(path, line_no,
                         "vertex coordinate " + std::to_string(axis) + " is '" + std::string(tok) +
                             "', not a number");
        }
        obj.positions.push_back(value);
      }
      // Anything after x y z (a w, or vertex colours) is ignored.
    } else if (key == "f" && faces) {
      const std::size_t first = obj.indices.size();
      for (std::string_view tok = next_token(line, &pos); !tok.empty();
           tok = next_token(line, &pos)) {
        const std::string_view ref = tok.substr(0, tok.find('/'));
        long index = 0;
        const auto [p, ec] = std::from_chars(ref.data(), ref.data() + ref.size(), index);
        if (ref.empty() || ec != std::errc() || p != ref.data() + ref.size() || index == 0) {
          return corrupt(path, line_no, "face vertex reference '" + std::string(tok) + "'");
        }
        const long v = static_cast<long>(obj.vertex_count());
        // Negative references count back from the last vertex read; positive ones are
        // 1-based and checked against the final vertex count below.
        const long zero_based = index < 0 ? v + index : index - 1;
        if (zero_based < 0 || zero_based > std::numeric_limits<uint32_t>::max()) {
          return corrupt(path, line_no,
                         "face vertex reference " + std::to_string(index) + " is out of range (" +
                             std::to_string(v) + " vertices so far)");
        }
        obj.indices.push_back(static_cast<uint32_t>(zero_based));
      }
      if (obj.indices.size() - first < 3) {
        return corrupt(
            path, line_no,
            "a face needs at least 3 vertices, has " + std::to_string(obj.indices.size() - first));
      }
      obj.offsets.push_back(static_cast<uint32_t>(obj.indices.size()));
    }
  }
  const std::size_t v = obj.vertex_count();
  for (std::size_t f = 0; f + 1 < obj.offsets.size(); ++f) {
    for (uint32_t i = obj.offsets[f]; i < obj.offsets[f + 1]; ++i) {
      if (obj.indices[i] >= v) {
        return make_error(Errc::kCorrupt,
                          path + ": face " + std::to_string(f + 1) + " refers to vertex " +
                              std::to_string(obj.indices[i] + 1) + " (1-based), but the file has " +
                              std::to_string(v) + " vertices");
      }
    }
  }
  return obj;
}

template Expected<ObjData<float>> read_obj<float>(const std::string&, bool);
template Expected<ObjData<double>> read_obj<double>(const std::string&, bool);

}  // namespace mt::facekit::detail
