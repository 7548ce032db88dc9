// Live Link Face packets: what Epic's Live Link Face app sends Unreal Engine's Live Link over
// UDP (port 11111 by default), so that a MetaHuman or any ARKit-rigged character in Unreal
// follows meshtalkd's face as it would an iPhone's (docs/avatars.md).
//
// Epic does not publish the layout. It is taken from Unreal's receiving side
// (AppleARKitFaceSupport, AppleARKitLiveLinkSource.cpp: the packet read with
// FNboSerializeFromBuffer, i.e. network byte order) as the open implementations that talk to
// it lay it out: PyLiveLinkFace (github.com/JimWest/PyLiveLinkFace) and its copy in
// NeuroSync_Player (github.com/AnimaVR/NeuroSync_Player, livelink/connect/pylivelinkface.py),
// and LLV (github.com/think-biq/LLV). All integers and floats big-endian:
//
//   uint8   packet version, 6
//   int32   byte length of the device id, then its UTF-8 bytes (no NUL)
//   int32   byte length of the subject name, then its UTF-8 bytes (no NUL)
//   int32   frame number            } Unreal's FQualifiedFrameTime: the frame, its fraction,
//   float32 sub-frame in [0, 1)     } and the frame rate numerator / denominator
//   int32   frame rate numerator    }
//   int32   frame rate denominator  }
//   uint8   blend shape count, 61
//   61 x float32: EARFaceBlendShape's order, which is ARKit's 52 (kArkitShapeNames) followed by
//                 head yaw, pitch, roll, left eye yaw, pitch, roll, right eye yaw, pitch, roll
//
// (PyLiveLinkFace writes the version as a little-endian uint32 followed by a 37-byte "$"-prefixed
// UUID: the same bytes as version 6, then a big-endian length 36 — '$' is 0x24 — and the UUID.)
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/outputs/udp.h"

namespace mt::outputs {

inline constexpr uint8_t kLiveLinkPacketVersion = 6;
inline constexpr std::size_t kLiveLinkValues = 61;
inline constexpr int kLiveLinkDefaultPort = 11111;

struct LiveLinkFrame {
  std::string device_id;  // at most 255 bytes
  std::string subject;    // at most 255 bytes: the Live Link subject Unreal lists
  int32_t frame = 0;
  float subframe = 0.0f;
  int32_t fps_num = 30, fps_den = 1;
  std::array<float, kLiveLinkValues> values{};  // EARFaceBlendShape order
};

// The packet of `frame` (device id and subject cut to 255 bytes) into `out`, which is cleared
// first and keeps its capacity: the sender reuses one buffer, so a frame allocates nothing.
void encode_livelink(const LiveLinkFrame& frame, std::vector<uint8_t>& out);

// Sends each frame's ARKit weights to one Live Link receiver.
class LiveLinkSender {
 public:
  // `weight_names`: the names of the weights send() is given (the segment's); the ones that are
  // ARKit shapes go to their place in the packet, the rest (and the head and eye rotations)
  // are 0. kInvalidArgument when none is an ARKit shape, or for a subject longer than 255 bytes.
  static Expected<std::unique_ptr<LiveLinkSender>> create(
      UdpDestination destination, std::string subject, int fps,
      const std::vector<std::string>& weight_names);
  // One packet; false when it was dropped (counted by the destination).
  bool send(uint64_t frame_number, std::span<const float> weights);
  const UdpDestination& destination() const { return destination_; }

 private:
  LiveLinkSender(UdpDestination d) : destination_(std::move(d)) {}
  UdpDestination destination_;
  LiveLinkFrame frame_;
  std::vector<int> slot_;  // per given weight: its index in the packet, or -1
  std::vector<uint8_t> packet_;
};

}  // namespace mt::outputs
