// OSC senders: each frame's weights as Open Sound Control messages over UDP, encoded by liblo
// (docs/avatars.md, "VMC" and "VRChat"). Two protocols:
//
//   vmc     the Virtual Motion Capture protocol (VSeeFace, VMagicMirror, Warudo, VRM apps; port
//           39539): one `/VMC/Ext/Blend/Val` message (string name, float value) per shape, then
//           `/VMC/Ext/Blend/Apply`. The shapes are the avatar's blend shape clips: ARKit's 52
//           under their "Perfect Sync" clip names (vmc_perfect_sync_shapes()), or VRM's
//           presets (vmc_vrm_preset_shapes(): the vowels A I U E O from the visemes, the
//           blinks) for avatars without Perfect Sync.
//   vrchat  VRChat's avatar parameters (port 9000): `/avatar/parameters/` + prefix + name with
//           one float, the VRCFaceTracking "Unified Expressions" parameters (their base shapes
//           and the combined ones avatars are commonly built with) computed from ARKit's
//           weights by unified_expressions_shapes(). One message per datagram: VRChat's
//           documentation describes messages, not bundles.
//
// VMC's messages go in OSC bundles ("immediate" time tag) of at most kOscMaxDatagram bytes, so
// that no datagram is fragmented on a 1500-byte network; the Apply message is the last one of
// the last bundle. Messages are built once, when the sender is made; a frame only writes the
// values into them and serialises into one buffer, so it allocates nothing.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/outputs/udp.h"

namespace mt::outputs {

inline constexpr int kVmcDefaultPort = 39539;
inline constexpr int kVrchatDefaultPort = 9000;
inline constexpr std::size_t kOscMaxDatagram = 1400;

enum class OscProtocol { kVmc, kVrchat };
// "vmc", "vrchat"; kInvalidArgument naming the value and the choices otherwise.
Expected<OscProtocol> parse_osc_protocol(const std::string& name);
const char* osc_protocol_name(OscProtocol protocol);

// One value an OSC receiver reads: clamp(offset + Σ coefficient · weight[source], lowest, 1),
// the sources being names of the frame's weights.
struct OscTerm {
  const char* source = nullptr;
  float coefficient = 1.0f;
};
struct OscShape {
  const char* name;  // the clip or parameter name the receiver knows
  OscTerm terms[4];  // unused terms have a null source
  float offset = 0.0f;
  float lowest = 0.0f;  // -1 for a signed parameter (JawX: right − left)
};

// The tables (their sources: osc.cpp).
std::span<const OscShape> vmc_perfect_sync_shapes();
std::span<const OscShape> vmc_vrm_preset_shapes();
std::span<const OscShape> unified_expressions_shapes();

enum class VmcShapes { kPerfectSync, kVrmPresets };
Expected<VmcShapes> parse_vmc_shapes(const std::string& name);  // "perfect-sync", "vrm"
const char* vmc_shapes_name(VmcShapes shapes);

class OscSender {
 public:
  // `weight_names`: the names of the weights send() is given (the segment's). A shape whose
  // sources are not all among them is not sent; kInvalidArgument when no shape is left.
  // `vrchat_prefix`: the parameter path's prefix for vrchat ("/avatar/parameters/" followed
  // by it, e.g. "v2/" or "FT/v2/"); ignored for vmc.
  static Expected<std::unique_ptr<OscSender>> create(UdpDestination destination,
                                                     OscProtocol protocol, VmcShapes vmc_shapes,
                                                     const std::string& vrchat_prefix,
                                                     const std::vector<std::string>& weight_names);
  ~OscSender();
  OscSender(const OscSender&) = delete;
  OscSender& operator=(const OscSender&) = delete;

  // One frame's datagrams; false when any was dropped (each is counted by the destination).
  bool send(std::span<const float> weights);
  const UdpDestination& destination() const { return destination_; }
  std::size_t shape_count() const { return shapes_.size(); }
  std::size_t datagrams_per_frame() const { return datagrams_.size(); }

 private:
  struct Resolved {
    std::string name;
    std::vector<std::pair<std::size_t, float>> terms;  // weight index, coefficient
    float offset = 0.0f, lowest = 0.0f;
    float* value = nullptr;  // the float argument inside its message, in host order
  };
  struct Datagram;
  explicit OscSender(UdpDestination d);
  UdpDestination destination_;
  std::vector<Resolved> shapes_;
  std::vector<std::unique_ptr<Datagram>> datagrams_;
  std::vector<uint8_t> packet_;
};

}  // namespace mt::outputs
