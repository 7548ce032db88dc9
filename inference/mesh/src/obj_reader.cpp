#include "mt/mesh/detail/obj_reader.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <string_view>

#include "mt/mesh/detail/file_util.h"

namespace mt::mesh::detail {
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

// "<path>:<line>:<column>: what", both 1-based.
Error corrupt(const std::string& path, std::size_t line_no, std::size_t column,
              const std::string& what) {
  return Error(Errc::kCorrupt,
               path + ":" + std::to_string(line_no) + ":" + std::to_string(column) + ": " + what);
}

// 1-based column of `tok`, a view into `line`.
std::size_t column_of(std::string_view line, std::string_view tok) {
  return static_cast<std::size_t>(tok.data() - line.data()) + 1;
}

std::string number_text(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

// A face reference beyond the vertices read so far: legal in OBJ if the vertex comes later,
// checked at the end, where it is still reported at its own line and column.
struct ForwardRef {
  uint32_t zero_based;
  std::size_t line, column;
  long index;
};

}  // namespace

template <typename T>
Expected<ObjData<T>> read_obj(const std::string& path, bool faces, double max_radius) {
  auto text = read_text_file(path);
  if (!text) return text.error();
  const std::string_view all(*text);
  ObjData<T> obj;
  obj.positions.reserve(all.size() / 24);  // ~"v x y z\n" per 24+ bytes
  std::vector<ForwardRef> forward;
  std::size_t line_no = 0;
  std::size_t start = 0;
  while (start < all.size()) {
    std::size_t end = all.find('\n', start);
    if (end == std::string_view::npos) end = all.size();
    const std::string_view line = all.substr(start, end - start);
    start = end + 1;
    ++line_no;
    // OBJ is text: a control byte (other than tab and CR) means a binary or corrupted file,
    // whose lines would otherwise be skipped as unknown statements.
    for (std::size_t i = 0; i < line.size(); ++i) {
      const auto c = static_cast<unsigned char>(line[i]);
      if ((c < 0x20 && c != '\t' && c != '\r') || c == 0x7f) {
        char hex[8];
        std::snprintf(hex, sizeof hex, "0x%02x", c);
        return corrupt(path, line_no, i + 1,
                       std::string("byte ") + hex + ": binary data, not OBJ text");
      }
    }
    std::size_t pos = 0;
    const std::string_view key = next_token(line, &pos);
    if (key == "v") {
      double squared = 0.0;
      std::string_view first_tok;
      for (int axis = 0; axis < 3; ++axis) {
        std::string_view tok = next_token(line, &pos);
        if (axis == 0) first_tok = tok.empty() ? line.substr(pos) : tok;
        const std::size_t col = tok.empty() ? line.size() + 1 : column_of(line, tok);
        const std::string tok_text(tok);
        if (tok.size() > 1 && tok[0] == '+') tok.remove_prefix(1);  // from_chars rejects '+'
        T value{};
        const auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), value);
        const std::string what = "vertex coordinate " + std::to_string(axis) + " is '" + tok_text;
        if (tok.empty() || (ec != std::errc() && ec != std::errc::result_out_of_range) ||
            p != tok.data() + tok.size())
          return corrupt(path, line_no, col, what + "', not a number");
        if (ec == std::errc::result_out_of_range)
          return corrupt(path, line_no, col, what + "', beyond the range of the reader's type");
        // from_chars reads "nan" and "inf" as numbers.
        if (!std::isfinite(value)) return corrupt(path, line_no, col, what + "', not finite");
        squared += static_cast<double>(value) * static_cast<double>(value);
        obj.positions.push_back(value);
      }
      const double radius = std::sqrt(squared);
      if (radius > max_radius)
        return corrupt(path, line_no, column_of(line, first_tok),
                       "vertex " + std::to_string(obj.vertex_count()) + " is " +
                           number_text(radius) + " from the origin, beyond the bound " +
                           number_text(max_radius));
      // Anything after x y z (a w, or vertex colours) is ignored.
    } else if (key == "f" && faces) {
      const std::size_t first = obj.indices.size();
      for (std::string_view tok = next_token(line, &pos); !tok.empty();
           tok = next_token(line, &pos)) {
        const std::string_view ref = tok.substr(0, tok.find('/'));
        long index = 0;
        const auto [p, ec] = std::from_chars(ref.data(), ref.data() + ref.size(), index);
        const std::size_t col = column_of(line, tok);
        if (ref.empty() || ec != std::errc() || p != ref.data() + ref.size() || index == 0) {
          return corrupt(path, line_no, col, "face vertex reference '" + std::string(tok) + "'");
        }
        const long v = static_cast<long>(obj.vertex_count());
        // Negative references count back from the last vertex read; positive ones are
        // 1-based and those beyond the vertices so far checked against the final count below.
        const long zero_based = index < 0 ? v + index : index - 1;
        if (zero_based < 0 || zero_based > std::numeric_limits<uint32_t>::max()) {
          return corrupt(path, line_no, col,
                         "face vertex reference " + std::to_string(index) + " is out of range (" +
                             std::to_string(v) + " vertices so far)");
        }
        if (zero_based >= v)
          forward.push_back({static_cast<uint32_t>(zero_based), line_no, col, index});
        obj.indices.push_back(static_cast<uint32_t>(zero_based));
      }
      if (obj.indices.size() - first < 3) {
        return corrupt(
            path, line_no, 1,
            "a face needs at least 3 vertices, has " + std::to_string(obj.indices.size() - first));
      }
      obj.offsets.push_back(static_cast<uint32_t>(obj.indices.size()));
    }
  }
  const std::size_t v = obj.vertex_count();
  for (const ForwardRef& r : forward) {
    if (r.zero_based >= v) {
      return corrupt(path, r.line, r.column,
                     "face vertex reference " + std::to_string(r.index) +
                         " is out of range: the file has " + std::to_string(v) + " vertices");
    }
  }
  return obj;
}

template Expected<ObjData<float>> read_obj<float>(const std::string&, bool, double);
template Expected<ObjData<double>> read_obj<double>(const std::string&, bool, double);

}  // namespace mt::mesh::detail
