// Frames from a segment, one after another, for the commands that consume them (watch,
// record): waits on the C client API, re-attaches when the writer restarts, and stops on
// SIGINT / SIGTERM. Single-threaded.
#pragma once

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "meshtalk/client.h"
#include "mt/core/error.h"

namespace mt::cli {

// Makes SIGINT and SIGTERM set a flag (without SA_RESTART, so waits return) instead of
// killing the process. Idempotent.
void install_stop_signals();
bool stop_requested();

struct ClientCloser {
  void operator()(mt_client* c) const { mt_client_close(c); }
};
using ClientPtr = std::unique_ptr<mt_client, ClientCloser>;

class FrameStream {
 public:
  // Attaches to `name`. Errors carry the client library's message ("no segment /x: is the
  // daemon running?"): kNotFound, kPermissionDenied, kCorrupt, kBadFormat (ABI), kBusy
  // (still being created), kIo. With wait_ms > 0 a segment that is absent, not ready yet or
  // closed is retried until it is there or wait_ms have passed; kEndOfStream on a stop signal.
  static Expected<std::unique_ptr<FrameStream>> open(const std::string& name, int wait_ms = 0);

  // Waits up to timeout_ms (< 0: without limit) for a frame newer than the last one returned.
  // A restarted writer is re-attached to and counted; its frames start a new numbering.
  // Errors: kTimeout (nothing within the time), kEndOfStream (a stop signal), others.
  Status next(int timeout_ms);

  std::span<const float> positions() const { return positions_; }
  // The frame's weights (blendshape weights, ARKit's names; none from a segment without) and
  // their names, from the same consistent copy as the positions.
  std::span<const float> weights() const { return weights_; }
  std::vector<std::string> weight_names() const;
  const mt_frame_info& info() const { return info_; }
  // True when the last frame came from a writer other than the previous frame's.
  bool new_writer() const { return new_writer_; }
  unsigned restarts() const { return restarts_; }
  mt_client* client() const { return client_.get(); }

 private:
  explicit FrameStream(ClientPtr client);
  Status reattach(int64_t deadline_ns);

  ClientPtr client_;
  std::vector<float> positions_;
  std::vector<float> weights_;
  mt_frame_info info_{};
  uint64_t last_frame_ = MT_CLIENT_ANY_FRAME;
  uint64_t generation_ = 0;
  bool new_writer_ = false;
  unsigned restarts_ = 0;
};

}  // namespace mt::cli
