// The inference loop: ring → Animator → shm::Writer. It owns the Animator and the audio
// timeline (the capture time up to which the model has heard sound or silence), applies the
// real-time policy (daemon.h, "Real time"), flags each frame from the Animator's summary of it
// and publishes it through Shared::writer. It takes the controller's requests from Shared
// (the mode, a reload's PendingSwap) and never touches the Gpio.
#pragma once

#include <deque>

#include "mt/core/stats.h"
#include "shared.h"

namespace mt::daemon {

class InferenceLoop {
 public:
  // The Animator and its template as Daemon::create() made them, the blendshape weights of the
  // frames on that template (null: none; the segment's weights are then zeros), the senders of
  // the weights (null: none), the settings.
  InferenceLoop(Shared& shared, std::unique_ptr<inference::Animator> animator,
                std::vector<float> template_positions, std::unique_ptr<FrameWeights> weights,
                std::unique_ptr<FrameSenders> senders, InferenceSettings settings);
  void run();  // the inference thread, until a stop is requested or a finite source ended

 private:
  using Kind = inference::SampleTag;
  struct HistoryChunk {
    AudioChunk chunk;
    Kind kind = Kind::kReal;
  };

  void loop();
  void apply_pending();
  void enter_mode(InferenceMode m);
  bool check_drop();
  void process_real(const AudioChunk& c);
  bool fill_if_due(int64_t now);
  void push(std::span<const float> samples, int64_t capture_ns, Kind kind, bool record = true);
  void push_silence(int64_t from_ns, int64_t samples, Kind kind);
  void on_frame(const inference::AnimatedFrame& f);
  void publish(uint64_t frame_number, int64_t capture_ns, uint32_t flags,
               std::span<const float> positions, bool counts_latency);
  void publish_rest_frame();
  void end_utterance(bool flush, const char* why);
  void maybe_write_stats(int64_t now, bool force = false);
  void wait_for_work(uint64_t seen, int64_t fill_deadline_ns);
  int64_t fill_lag_ns() const;
  void report(int64_t now);

  Shared& s_;
  const int rate_;
  const int64_t chunk_ns_;
  std::unique_ptr<inference::Animator> animator_;
  std::vector<float> template_;
  std::unique_ptr<FrameWeights> weights_;
  std::unique_ptr<FrameSenders> senders_;
  std::vector<float> no_weights_;  // zeros: the segment's weights without expression shapes
  InferenceSettings settings_;
  InferenceMode mode_ = InferenceMode::kLive;
  inference::FrameCallback callback_;

  // The timeline: capture time (Devices::clock) of the end of the audio pushed so far; < 0
  // before the first audio of a new run.
  int64_t stream_ns_ = -1;
  Kind last_kind_ = Kind::kReal;
  // Set while the audio pushed last is captured audio of capture run run_ (AudioChunk) and
  // nothing came after it: a chunk of the same run then starts at next_position_ unless
  // samples were lost (or repeated) in between.
  bool positions_valid_ = false;
  uint32_t run_ = 0;
  uint64_t next_position_ = 0;
  // The utterance was restarted by a problem (a drop, a long gap, a model error): its first
  // frames, which have no history, are flagged degraded.
  bool cold_start_ = false;
  std::deque<HistoryChunk> history_;
  int64_t suppress_until_ns_ = INT64_MIN;  // replaying history: frames up to here are old

  uint64_t next_frame_ = 0;
  int64_t last_capture_ns_ = INT64_MIN;
  SlidingWindow latency_;
  int64_t next_stats_ns_ = 0;
  int64_t fps_mark_ns_ = 0;
  uint64_t fps_mark_frames_ = 0;
  uint64_t dropped_samples_ = 0;  // by this loop's policy; the ring's overflow is added
  int internal_errors_ = 0;
  std::vector<float> silence_;
};

}  // namespace mt::daemon
