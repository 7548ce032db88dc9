// A small JSON writer for the command line's --json output: one object per line, keys in
// insertion order, numbers printed so that they parse back exactly enough for scripts.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace mt {

class JsonObject {
 public:
  JsonObject& add(std::string_view key, std::string_view value);
  JsonObject& add(std::string_view key, const char* value) { return add(key, std::string_view(value)); }
  JsonObject& add(std::string_view key, const std::string& value) { return add(key, std::string_view(value)); }
  JsonObject& add(std::string_view key, double value);
  JsonObject& add(std::string_view key, int64_t value);
  JsonObject& add(std::string_view key, uint64_t value);
  JsonObject& add(std::string_view key, int value) { return add(key, static_cast<int64_t>(value)); }
  JsonObject& add(std::string_view key, unsigned value) { return add(key, static_cast<uint64_t>(value)); }
  JsonObject& add(std::string_view key, bool value);
  JsonObject& add_null(std::string_view key);
  // Inserts an already-serialised JSON value (an object or array) under `key`.
  JsonObject& add_raw(std::string_view key, std::string_view json);
  std::string str() const { return "{" + body_ + "}"; }

 private:
  void key(std::string_view k);
  std::string body_;
};

// `text` as a JSON string literal, with quotes and escapes.
std::string json_quote(std::string_view text);

}  // namespace mt
