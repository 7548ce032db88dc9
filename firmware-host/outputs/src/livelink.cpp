// Live Link Face packets. Contract and sources of the layout: include/mt/outputs/livelink.h.
#include "mt/outputs/livelink.h"

#include <unistd.h>

#include <algorithm>
#include <cstring>

#include "mt/inference/arkit.h"

namespace mt::outputs {
namespace {

void put_u8(std::vector<uint8_t>& out, uint8_t v) { out.push_back(v); }

void put_u32(std::vector<uint8_t>& out, uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8) out.push_back(static_cast<uint8_t>(v >> shift));
}

void put_f32(std::vector<uint8_t>& out, float f) {
  uint32_t bits = 0;
  std::memcpy(&bits, &f, sizeof bits);
  put_u32(out, bits);
}

void put_string(std::vector<uint8_t>& out, const std::string& s) {
  const std::size_t n = std::min<std::size_t>(s.size(), 255);
  put_u32(out, static_cast<uint32_t>(n));
  out.insert(out.end(), s.begin(), s.begin() + static_cast<std::ptrdiff_t>(n));
}

}  // namespace

void encode_livelink(const LiveLinkFrame& f, std::vector<uint8_t>& out) {
  out.clear();
  out.reserve(1 + 4 + f.device_id.size() + 4 + f.subject.size() + 16 + 1 + 4 * kLiveLinkValues);
  put_u8(out, kLiveLinkPacketVersion);
  put_string(out, f.device_id);
  put_string(out, f.subject);
  put_u32(out, static_cast<uint32_t>(f.frame));
  put_f32(out, f.subframe);
  put_u32(out, static_cast<uint32_t>(f.fps_num));
  put_u32(out, static_cast<uint32_t>(f.fps_den));
  put_u8(out, static_cast<uint8_t>(kLiveLinkValues));
  for (float v : f.values) put_f32(out, v);
}

Expected<std::unique_ptr<LiveLinkSender>> LiveLinkSender::create(
    UdpDestination destination, std::string subject, int fps,
    const std::vector<std::string>& weight_names) {
  if (subject.empty() || subject.size() > 255)
    return Error(Errc::kInvalidArgument,
                 "output.livelink.subject: 1 to 255 bytes, not " + std::to_string(subject.size()));
  std::unique_ptr<LiveLinkSender> s(new LiveLinkSender(std::move(destination)));
  bool any = false;
  for (const std::string& name : weight_names) {
    const auto& arkit = inference::kArkitShapeNames;
    const auto it =
        std::find_if(arkit.begin(), arkit.end(), [&](const char* a) { return name == a; });
    s->slot_.push_back(it == arkit.end() ? -1 : static_cast<int>(it - arkit.begin()));
    any = any || it != arkit.end();
  }
  if (!any)
    return Error(Errc::kInvalidArgument,
                 "output.livelink: the frames carry no ARKit blendshape weights to send (the "
                 "model ships no expression shapes, or model.expressions is none)");
  char host[256] = "";
  (void)::gethostname(host, sizeof host - 1);
  s->frame_.device_id = std::string("meshtalkd@") + host;
  s->frame_.subject = std::move(subject);
  s->frame_.fps_num = fps;
  s->frame_.fps_den = 1;
  return s;
}

bool LiveLinkSender::send(uint64_t frame_number, std::span<const float> weights) {
  frame_.frame = static_cast<int32_t>(frame_number & 0x7fffffffu);
  frame_.values.fill(0.0f);
  for (std::size_t i = 0; i < weights.size() && i < slot_.size(); ++i)
    if (slot_[i] >= 0) frame_.values[static_cast<std::size_t>(slot_[i])] = weights[i];
  encode_livelink(frame_, packet_);
  return destination_.send(packet_);
}

}  // namespace mt::outputs
