// A liblo OSC server on an ephemeral UDP port (liblo binds every interface), for the tests of
// the OSC senders: it records every message (path, type tags, its string and float) and bundles.
#pragma once

#include <lo/lo.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

namespace mt::testing {

class OscReceiver {
 public:
  struct Message {
    std::string path, types;
    std::string s;
    float f = NAN;
  };
  OscReceiver() {
    server_ = lo_server_new_with_proto(nullptr, LO_UDP, nullptr);
    lo_server_add_method(server_, nullptr, nullptr, &OscReceiver::on_message, this);
    lo_server_add_bundle_handlers(server_, &OscReceiver::on_bundle_start,
                                  &OscReceiver::on_bundle_end, this);
  }
  ~OscReceiver() { lo_server_free(server_); }
  int port() const { return lo_server_get_port(server_); }
  // Receives until `count` messages arrived or nothing came for 2 s.
  void receive(std::size_t count) {
    while (messages.size() < count)
      if (lo_server_recv_noblock(server_, 2000) <= 0) return;
  }
  std::vector<Message> messages;
  int bundles = 0;
  std::vector<std::size_t> bundle_sizes;  // messages per bundle

 private:
  static int on_message(const char* path, const char* types, lo_arg** argv, int argc, lo_message,
                        void* self) {
    auto* r = static_cast<OscReceiver*>(self);
    Message m;
    m.path = path;
    m.types = types;
    // The arguments through char and float pointers: liblo aligns them to 4 bytes, not to
    // the lo_arg union's 8.
    for (int i = 0; i < argc; ++i) {
      if (types[i] == 's') m.s = static_cast<const char*>(static_cast<const void*>(argv[i]));
      if (types[i] == 'f') std::memcpy(&m.f, argv[i], sizeof m.f);
    }
    r->messages.push_back(m);
    ++r->in_bundle_;
    return 0;
  }
  static int on_bundle_start(lo_timetag, void* self) {
    auto* r = static_cast<OscReceiver*>(self);
    ++r->bundles;
    r->in_bundle_ = 0;
    return 0;
  }
  static int on_bundle_end(void* self) {
    auto* r = static_cast<OscReceiver*>(self);
    r->bundle_sizes.push_back(r->in_bundle_);
    return 0;
  }
  lo_server server_ = nullptr;
  std::size_t in_bundle_ = 0;
};

}  // namespace mt::testing
