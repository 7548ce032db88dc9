// Fault injection by wrapping (STYLE.md §5): FaultInjectingSource wraps any AudioSource and,
// following a seeded script, adds the faults a headset microphone really has. The wrapped
// source stays untouched; the wrapper keeps the AudioSource contract (hal/audio_source.h).
//
// Times are stream seconds: a fault fires at the first block whose position (in frames, lost
// ones included) has reached at_s × rate, so a script is reproducible whatever the clock does.
//   overrun   the block in hand and the audio up to the fault's end are lost: read() returns
//             kOverrun at once, lost_frames() grows by that many frames, and later blocks
//             start after the gap.
//   stall     no data for duration_s of clock time; the wrapped source keeps capturing, so a
//             stall longer than its buffer makes it overrun, as a real device would.
//   loss      the microphone is unplugged for duration_s: read() returns kDeviceGone and
//             state() is kUnavailable; the audio of that time is discarded; then it returns.
//   clip      samples clipped to ±amount (0..1) for duration_s.
//   silence   samples zeroed for duration_s.
//   dc        amount added to every sample (then clamped to ±1) for duration_s.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "mt/core/clock.h"
#include "mt/hal/audio_source.h"

namespace mt::sim {

enum class FaultKind { kOverrun, kStall, kLoss, kClip, kSilence, kDc };
inline constexpr std::size_t kFaultKinds = 6;
const char* fault_kind_name(FaultKind kind);

// The latest start and the longest duration of a scripted fault: 10^6 s, about 11.6 days.
inline constexpr double kMaxFaultSeconds = 1e6;

struct Fault {
  FaultKind kind = FaultKind::kOverrun;
  double at_s = 0;
  double duration_s = 0;
  float amount = 0;  // clip level or dc offset
};

class FaultScript {
 public:
  FaultScript() = default;
  explicit FaultScript(std::vector<Fault> faults);
  // "overrun@1.5+0.2; stall@3+0.5; loss@5+2; clip@7+1:0.2; silence@9+1; dc@11+1:0.3"
  // (kind@start_s+duration_s[:amount], separated by ';'; start and duration within
  // 0..kMaxFaultSeconds). Errors name the bad entry.
  static Expected<FaultScript> parse(const std::string& text);
  // Faults of the given kinds at exponentially distributed gaps (mean mean_gap_s) over
  // [0, total_s), with seeded durations (0.05..1 s) and amounts. Same seed, same script.
  static FaultScript random(uint64_t seed, double total_s, double mean_gap_s,
                            std::vector<FaultKind> kinds = {FaultKind::kOverrun, FaultKind::kStall,
                                                            FaultKind::kLoss, FaultKind::kClip,
                                                            FaultKind::kSilence, FaultKind::kDc});
  const std::vector<Fault>& faults() const { return faults_; }
  std::string to_string() const;

 private:
  std::vector<Fault> faults_;  // sorted by at_s
};

class FaultInjectingSource final : public hal::AudioSource {
 public:
  // `clock` (nullptr: MonotonicClock) times stalls; it should be the wrapped source's clock.
  FaultInjectingSource(std::unique_ptr<hal::AudioSource> inner, FaultScript script,
                       Clock* clock = nullptr);
  ~FaultInjectingSource() override;
  hal::AudioSource& inner() { return *inner_; }
  // How many faults of `kind` have fired since open().
  uint64_t fired(FaultKind kind) const { return fired_[static_cast<std::size_t>(kind)]; }

 private:
  Status do_open(const hal::AudioConfig& config) override;
  Expected<hal::AudioBlock> do_read(std::span<float> out, int64_t timeout_ns) override;
  void do_close() override;
  std::string do_describe() const override;
  Expected<hal::AudioBlock> read_inner(std::span<float> out, int64_t deadline);
  void apply_sample_faults(std::span<float> samples, const hal::AudioBlock& block) const;
  void sync_inner_losses();

  std::unique_ptr<hal::AudioSource> inner_;
  FaultScript script_;
  Clock* clock_;
  std::size_t next_ = 0;            // next fault of the script to fire
  std::vector<Fault> active_;       // sample faults in progress or ahead
  int64_t stall_until_ns_ = 0;
  uint64_t loss_until_pos_ = 0;     // stream position at which an unplug ends
  uint64_t discard_until_pos_ = 0;  // audio before this position was lost to an overrun
  bool lost_ = false;
  uint64_t inner_lost_seen_ = 0;
  std::array<uint64_t, kFaultKinds> fired_{};
  std::vector<float> scratch_;
};

}  // namespace mt::sim
