// OSC senders, encoded by liblo. Contract: include/mt/outputs/osc.h; the tables:
// osc_tables.cpp.
#include "mt/outputs/osc.h"

#include <lo/lo.h>

#include <algorithm>

namespace mt::outputs {

namespace {
constexpr const char* kVmcValPath = "/VMC/Ext/Blend/Val";
constexpr const char* kVmcApplyPath = "/VMC/Ext/Blend/Apply";
constexpr const char* kVrchatRoot = "/avatar/parameters/";
}  // namespace

Expected<OscProtocol> parse_osc_protocol(const std::string& name) {
  if (name == "vmc") return OscProtocol::kVmc;
  if (name == "vrchat") return OscProtocol::kVrchat;
  return Error(Errc::kInvalidArgument, "output.osc.protocol: '" + name + "' is not vmc or vrchat");
}

const char* osc_protocol_name(OscProtocol protocol) {
  return protocol == OscProtocol::kVmc ? "vmc" : "vrchat";
}

Expected<VmcShapes> parse_vmc_shapes(const std::string& name) {
  if (name == "perfect-sync") return VmcShapes::kPerfectSync;
  if (name == "vrm") return VmcShapes::kVrmPresets;
  return Error(Errc::kInvalidArgument,
               "output.osc.vmc_shapes: '" + name + "' is not perfect-sync or vrm");
}

const char* vmc_shapes_name(VmcShapes shapes) {
  return shapes == VmcShapes::kPerfectSync ? "perfect-sync" : "vrm";
}

// One datagram: a liblo bundle, which owns its messages (vmc), or one message (vrchat). The
// paths they point at live in the sender (shapes_ is complete before the first datagram is
// made, so its strings never move).
struct OscSender::Datagram {
  lo_bundle bundle = nullptr;
  lo_message message = nullptr;
  const char* path = nullptr;
  ~Datagram() {
    if (bundle != nullptr) lo_bundle_free_recursive(bundle);
    if (message != nullptr) lo_message_free(message);
  }
  std::size_t length() const {
    return bundle != nullptr ? lo_bundle_length(bundle) : lo_message_length(message, path);
  }
};

OscSender::OscSender(UdpDestination d) : destination_(std::move(d)) {}
OscSender::~OscSender() = default;

Expected<std::unique_ptr<OscSender>> OscSender::create(
    UdpDestination destination, OscProtocol protocol, VmcShapes vmc_shapes,
    const std::string& vrchat_prefix, const std::vector<std::string>& weight_names) {
  std::unique_ptr<OscSender> s(new OscSender(std::move(destination)));
  const bool vmc = protocol == OscProtocol::kVmc;
  const std::span<const OscShape> table = !vmc ? unified_expressions_shapes()
                                          : vmc_shapes == VmcShapes::kPerfectSync
                                              ? vmc_perfect_sync_shapes()
                                              : vmc_vrm_preset_shapes();
  for (const OscShape& shape : table) {
    Resolved r;
    r.name = vmc ? std::string(shape.name) : std::string(kVrchatRoot) + vrchat_prefix + shape.name;
    r.offset = shape.offset;
    r.lowest = shape.lowest;
    bool complete = true;
    for (const OscTerm& t : shape.terms) {
      if (t.source == nullptr) break;
      const auto it = std::find(weight_names.begin(), weight_names.end(), t.source);
      if (it == weight_names.end()) {
        complete = false;
        break;
      }
      r.terms.emplace_back(static_cast<std::size_t>(it - weight_names.begin()), t.coefficient);
    }
    if (complete && !r.terms.empty()) s->shapes_.push_back(std::move(r));
  }
  const std::string what = std::string("output.osc (") + osc_protocol_name(protocol) + ")";
  if (s->shapes_.empty())
    return Error(Errc::kInvalidArgument,
                 what +
                     ": the frames carry none of the weights its shapes are made of (the "
                     "model ships no expression shapes, or model.expressions is none)");
  const Error no_memory(Errc::kInternal, what + ": out of memory");

  // vmc: the messages packed greedily into bundles of at most kOscMaxDatagram bytes.
  auto add_to_bundle = [&](const char* path, lo_message m) -> Status {
    const std::size_t length = 4 + lo_message_length(m, path);
    if (s->datagrams_.empty() || s->datagrams_.back()->length() + length > kOscMaxDatagram) {
      auto d = std::make_unique<Datagram>();
      d->bundle = lo_bundle_new(LO_TT_IMMEDIATE);
      if (d->bundle == nullptr) {
        lo_message_free(m);
        return no_memory;
      }
      s->datagrams_.push_back(std::move(d));
    }
    if (lo_bundle_add_message(s->datagrams_.back()->bundle, path, m) != 0) {
      lo_message_free(m);
      return no_memory;
    }
    return Status::Ok();
  };
  for (Resolved& r : s->shapes_) {
    lo_message m = lo_message_new();
    if (m == nullptr) return no_memory;
    if (vmc) lo_message_add_string(m, r.name.c_str());
    lo_message_add_float(m, 0.0f);
    // liblo keeps the arguments in host order and converts a copy when serialising: the
    // float argument is written in place each frame. Its address is the lo_arg union's (every
    // member at offset 0), which liblo aligns to 4 bytes only: the float is reached through a
    // float pointer, never through the 8-byte-aligned union.
    r.value = static_cast<float*>(static_cast<void*>(lo_message_get_argv(m)[vmc ? 1 : 0]));
    if (vmc) {
      MT_RETURN_IF_ERROR(add_to_bundle(kVmcValPath, m));
    } else {
      auto d = std::make_unique<Datagram>();
      d->message = m;
      d->path = r.name.c_str();
      s->datagrams_.push_back(std::move(d));
    }
  }
  if (vmc) {
    lo_message apply = lo_message_new();
    if (apply == nullptr) return no_memory;
    MT_RETURN_IF_ERROR(add_to_bundle(kVmcApplyPath, apply));
  }
  std::size_t largest = 0;
  for (const auto& d : s->datagrams_) largest = std::max(largest, d->length());
  s->packet_.assign(largest, 0);
  return s;
}

bool OscSender::send(std::span<const float> weights) {
  for (Resolved& r : shapes_) {
    float v = r.offset;
    for (const auto& [index, coefficient] : r.terms)
      if (index < weights.size()) v += coefficient * weights[index];
    *r.value = std::clamp(v, r.lowest, 1.0f);
  }
  bool all = true;
  for (const auto& d : datagrams_) {
    // Into the buffer sized for the largest datagram at create(): never allocates.
    std::size_t size = packet_.size();
    if (d->bundle != nullptr)
      (void)lo_bundle_serialise(d->bundle, packet_.data(), &size);
    else
      (void)lo_message_serialise(d->message, d->path, packet_.data(), &size);
    all = destination_.send(std::span<const uint8_t>(packet_.data(), size)) && all;
  }
  return all;
}

}  // namespace mt::outputs
