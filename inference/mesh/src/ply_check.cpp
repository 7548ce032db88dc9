#include "ply_check.h"

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>
#include <string_view>
#include <vector>

namespace mt::mesh::detail {
namespace {

enum class Format { kAscii, kLittle, kBig };

struct Type {
  const char* name;
  int bytes;
  bool integer;
  bool is_signed;
};

constexpr Type kTypes[] = {
    {"char", 1, true, true},    {"uchar", 1, true, false},  {"short", 2, true, true},
    {"ushort", 2, true, false}, {"int", 4, true, true},     {"uint", 4, true, false},
    {"float", 4, false, true},  {"double", 8, false, true}, {"int8", 1, true, true},
    {"uint8", 1, true, false},  {"int16", 2, true, true},   {"uint16", 2, true, false},
    {"int32", 4, true, true},   {"uint32", 4, true, false}, {"float32", 4, false, true},
    {"float64", 8, false, true}};

const Type* find_type(const std::string& name) {
  for (const Type& t : kTypes)
    if (name == t.name) return &t;
  return nullptr;
}

struct Property {
  const Type* count = nullptr;  // set for a list
  const Type* value = nullptr;
};

struct Element {
  std::string name;
  uintmax_t count = 0;
  std::vector<Property> properties;
};

struct Header {
  Format format = Format::kAscii;
  std::vector<Element> elements;
  std::size_t body_offset = 0;  // first byte after the end_header line
  int body_line = 0;            // 1-based number of the body's first line
};

Error corrupt(const std::string& path, int line, const std::string& why) {
  return Error(Errc::kCorrupt, path + ":" + std::to_string(line) + ": " + why);
}

Expected<Header> parse_header(const std::string& path, const std::string& file) {
  Header h;
  std::size_t pos = 0;
  for (int number = 1; pos < file.size(); ++number) {
    const std::size_t nl = file.find('\n', pos);
    const std::size_t end = nl == std::string::npos ? file.size() : nl;
    std::string line = file.substr(pos, end - pos);
    pos = nl == std::string::npos ? file.size() : nl + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    auto bad = [&](const std::string& why) { return corrupt(path, number, "PLY header: " + why); };
    if (std::any_of(line.begin(), line.end(), [](char c) {
          const auto u = static_cast<unsigned char>(c);
          return u > 0x7e || (u < 0x20 && u != '\t');
        }))
      return bad("a control byte or one above ASCII");
    std::istringstream words(line);
    std::vector<std::string> w;
    for (std::string word; words >> word;) w.push_back(word);
    const std::string first = w.empty() ? "" : w[0];
    if (number == 1) {
      if (line != "ply") return bad("the file does not start with 'ply'");
      continue;
    }
    if (number == 2) {
      if (w.size() != 3 || first != "format" || w[2] != "1.0" ||
          (w[1] != "ascii" && w[1] != "binary_little_endian" && w[1] != "binary_big_endian"))
        return bad("expected 'format ascii|binary_little_endian|binary_big_endian 1.0'");
      h.format = w[1] == "ascii"                  ? Format::kAscii
                 : w[1] == "binary_little_endian" ? Format::kLittle
                                                  : Format::kBig;
      continue;
    }
    if (first == "end_header" && w.size() == 1) {
      h.body_offset = pos;
      h.body_line = number + 1;
      return h;
    }
    if (first == "comment" || first == "obj_info") continue;
    if (first == "element") {
      uintmax_t n = 0;
      const std::string count = w.size() == 3 ? w[2] : "";
      const auto r = std::from_chars(count.data(), count.data() + count.size(), n);
      if (r.ec != std::errc() || r.ptr != count.data() + count.size())
        return bad("expected 'element NAME COUNT'");
      // Every element takes at least one byte of the body.
      if (n > file.size())
        return bad("declares " + count + " " + w[1] + " elements, more than the file's " +
                   std::to_string(file.size()) + " bytes can hold");
      h.elements.push_back({w[1], n, {}});
      continue;
    }
    if (first == "property") {
      if (h.elements.empty()) return bad("a property before the first element");
      if (w.size() == 3 && find_type(w[1])) {
        h.elements.back().properties.push_back({nullptr, find_type(w[1])});
        continue;
      }
      if (w.size() == 5 && w[1] == "list" && find_type(w[2]) && find_type(w[3])) {
        if (!find_type(w[2])->integer) return bad("a list whose length type is not an integer");
        h.elements.back().properties.push_back({find_type(w[2]), find_type(w[3])});
        continue;
      }
      return bad("expected 'property TYPE NAME' or 'property list TYPE TYPE NAME'");
    }
    return bad("unknown line '" + line.substr(0, 40) + "'");
  }
  return Error(Errc::kCorrupt, path + ": PLY header without end_header");
}

// A number of `type` in ASCII: an integer within the type's range, or any decimal number.
bool ascii_number(std::string_view token, const Type& type, long* value = nullptr) {
  const char* b = token.data();
  const char* e = b + token.size();
  if (type.integer) {
    long long v = 0;
    const auto r = std::from_chars(b, e, v);
    if (r.ec != std::errc() || r.ptr != e) return false;
    const long long hi =
        type.is_signed ? (1LL << (8 * type.bytes - 1)) - 1 : (1LL << (8 * type.bytes)) - 1;
    const long long lo = type.is_signed ? -hi - 1 : 0;
    if (v < lo || v > hi) return false;
    if (value) *value = static_cast<long>(std::clamp<long long>(v, -(1LL << 40), 1LL << 40));
    return true;
  }
  double v = 0;
  const auto r = std::from_chars(b, e, v);
  // Out of range (1e999) is refused; nan and inf parse and are the caller's to refuse.
  return r.ec == std::errc() && r.ptr == e;
}

Status check_ascii_body(const std::string& path, const std::string& file, const Header& h) {
  std::size_t pos = h.body_offset;
  int number = h.body_line;
  auto next_line = [&](std::vector<std::string_view>& tokens) {
    tokens.clear();
    while (pos < file.size()) {
      const std::size_t nl = file.find('\n', pos);
      const std::size_t end = nl == std::string::npos ? file.size() : nl;
      const std::string_view line(file.data() + pos, end - pos);
      pos = nl == std::string::npos ? file.size() : nl + 1;
      ++number;
      for (std::size_t i = 0; i < line.size();) {
        while (i < line.size() && std::strchr(" \t\r", line[i])) ++i;
        std::size_t j = i;
        while (j < line.size() && !std::strchr(" \t\r", line[j])) ++j;
        if (j > i) tokens.push_back(line.substr(i, j - i));
        i = j;
      }
      if (!tokens.empty()) return true;  // blank lines are skipped
    }
    return false;
  };
  std::vector<std::string_view> tokens;
  for (const Element& el : h.elements) {
    for (uintmax_t k = 0; k < el.count; ++k) {
      const std::string which = "PLY " + el.name + " " + std::to_string(k + 1) + " (1-based)";
      if (!next_line(tokens))
        return Error(Errc::kCorrupt,
                     path + ": the body ends before " + which + " of " + std::to_string(el.count));
      const int line = number - 1;
      std::size_t t = 0;
      for (const Property& p : el.properties) {
        if (t >= tokens.size()) return corrupt(path, line, which + ": too few numbers");
        if (p.count) {
          long n = -1;
          if (!ascii_number(tokens[t], *p.count, &n) || n < 0 || n > kMaxPlyListLength)
            return corrupt(path, line,
                           which + ": list length '" + std::string(tokens[t].substr(0, 20)) +
                               "' is not an integer in [0, " + std::to_string(kMaxPlyListLength) +
                               "]");
          ++t;
          if (tokens.size() - t < static_cast<std::size_t>(n))
            return corrupt(
                path, line,
                which + ": a list of " + std::to_string(n) + " with fewer numbers after it");
          for (long i = 0; i < n; ++i, ++t)
            if (!ascii_number(tokens[t], *p.value))
              return corrupt(path, line,
                             which + ": '" + std::string(tokens[t].substr(0, 20)) + "' is not a " +
                                 p.value->name);
        } else {
          if (!ascii_number(tokens[t], *p.value))
            return corrupt(path, line,
                           which + ": '" + std::string(tokens[t].substr(0, 20)) + "' is not a " +
                               p.value->name);
          ++t;
        }
      }
      if (t != tokens.size())
        return corrupt(
            path, line,
            which + ": " + std::to_string(tokens.size() - t) + " numbers more than its properties");
    }
  }
  return Status::Ok();
}

Status check_binary_body(const std::string& path, const std::string& file, const Header& h) {
  std::size_t pos = h.body_offset;
  auto read_length = [&](const Type& type, long* n) {
    if (file.size() - pos < static_cast<std::size_t>(type.bytes)) return false;
    unsigned char b[8] = {};
    std::memcpy(b, file.data() + pos, static_cast<std::size_t>(type.bytes));
    if (h.format == Format::kBig) std::reverse(b, b + type.bytes);
    uint64_t u = 0;
    for (int i = type.bytes - 1; i >= 0; --i) u = (u << 8) | b[i];
    int64_t v = static_cast<int64_t>(u);
    if (type.is_signed && type.bytes < 8 && (u >> (8 * type.bytes - 1)) & 1)
      v = static_cast<int64_t>(u) - (int64_t{1} << (8 * type.bytes));
    *n = static_cast<long>(std::clamp<int64_t>(v, -1, kMaxPlyListLength + 1));
    pos += static_cast<std::size_t>(type.bytes);
    return true;
  };
  for (const Element& el : h.elements) {
    for (uintmax_t k = 0; k < el.count; ++k) {
      const std::string which = "PLY " + el.name + " " + std::to_string(k + 1) + " (1-based)";
      auto truncated = [&] {
        return Error(Errc::kCorrupt,
                     path + ": the body ends inside " + which + " of " + std::to_string(el.count));
      };
      for (const Property& p : el.properties) {
        std::size_t n = 1;
        if (p.count) {
          long len = 0;
          if (!read_length(*p.count, &len)) return truncated();
          if (len < 0 || len > kMaxPlyListLength)
            return Error(Errc::kCorrupt, path + ": byte " + std::to_string(pos) + ": " + which +
                                             ": a list length outside [0, " +
                                             std::to_string(kMaxPlyListLength) + "]");
          n = static_cast<std::size_t>(len);
        }
        const std::size_t bytes = n * static_cast<std::size_t>(p.value->bytes);
        if (file.size() - pos < bytes) return truncated();
        pos += bytes;
      }
    }
  }
  return Status::Ok();
}

}  // namespace

Status check_ply(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error(Errc::kIo, path + ": cannot open for reading");
  const std::string file((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return Error(Errc::kIo, path + ": read error");
  auto header = parse_header(path, file);
  if (!header) return header.error();
  return header->format == Format::kAscii ? check_ascii_body(path, file, *header)
                                          : check_binary_body(path, file, *header);
}

}  // namespace mt::mesh::detail
