// A Live Link Face packet parser written from the layout described in
// firmware-host/outputs/include/mt/outputs/livelink.h (not from the encoder): what a receiver
// such as Unreal's reads. For the tests of the sender and of the daemon.
#pragma once

#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <vector>

namespace mt::testing {

struct ParsedLiveLink {
  uint8_t version = 0;
  std::string device_id, subject;
  int32_t frame = 0, fps_num = 0, fps_den = 0;
  float subframe = 0;
  std::vector<float> values;
};

inline std::optional<ParsedLiveLink> parse_livelink(const std::vector<uint8_t>& b) {
  std::size_t at = 0;
  auto u32 = [&](uint32_t* v) {
    if (at + 4 > b.size()) return false;
    *v = (uint32_t{b[at]} << 24) | (uint32_t{b[at + 1]} << 16) | (uint32_t{b[at + 2]} << 8) |
         b[at + 3];
    at += 4;
    return true;
  };
  auto str = [&](std::string* s) {
    uint32_t n = 0;
    if (!u32(&n) || at + n > b.size()) return false;
    s->assign(reinterpret_cast<const char*>(b.data() + at), n);
    at += n;
    return true;
  };
  auto f32 = [&](float* f) {
    uint32_t bits = 0;
    if (!u32(&bits)) return false;
    std::memcpy(f, &bits, 4);
    return true;
  };
  ParsedLiveLink p;
  if (b.empty()) return std::nullopt;
  p.version = b[at++];
  uint32_t frame = 0, num = 0, den = 0;
  if (!str(&p.device_id) || !str(&p.subject) || !u32(&frame) || !f32(&p.subframe) || !u32(&num) ||
      !u32(&den) || at >= b.size())
    return std::nullopt;
  p.frame = static_cast<int32_t>(frame);
  p.fps_num = static_cast<int32_t>(num);
  p.fps_den = static_cast<int32_t>(den);
  const uint8_t count = b[at++];
  for (uint8_t i = 0; i < count; ++i) {
    float v = 0;
    if (!f32(&v)) return std::nullopt;
    p.values.push_back(v);
  }
  if (at != b.size()) return std::nullopt;  // nothing after the values
  return p;
}

}  // namespace mt::testing
