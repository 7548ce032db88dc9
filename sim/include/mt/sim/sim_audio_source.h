// Simulated microphone: a full AudioSource (contract: hal/audio_source.h) that replays an
// audio file or a synthetic signal at real-time pace, measured on an injectable Clock. With a
// SimulatedClock in fast-forward mode a minute of audio plays in milliseconds, with the same
// blocks, timestamps and positions it would have in real time.
//
// Pacing. The simulated device captures continuously from open(): the frames of period k
// (period = AudioConfig::period_ns) become readable when the clock reaches the end of that
// period, and their capture time is its start. A caller that falls behind by more than the
// buffer (periods × period) loses everything captured since its last read, as after an ALSA
// overrun: read() returns kOverrun and lost_frames() grows.
//
// End. A file source without looping delivers its last partial period, then kEndOfStream.
// Signals never end. The file is decoded and converted to the requested rate and channels at
// open(), so the hot path only copies.
#pragma once

#include <memory>
#include <string>

#include "mt/core/clock.h"
#include "mt/hal/audio_source.h"
#include "mt/sim/signal.h"
#include "mt/sim/wav_file.h"

namespace mt::sim {

struct SimAudioOptions {
  Clock* clock = nullptr;  // nullptr: MonotonicClock; must outlive the source
  bool loop = false;       // replay the file from the start when it ends
};

class SimAudioSource final : public hal::AudioSource {
 public:
  // Reads and validates the file now, so a bad file fails here, naming it.
  static Expected<std::unique_ptr<SimAudioSource>> from_file(const std::string& path,
                                                             SimAudioOptions options = {});
  static std::unique_ptr<SimAudioSource> from_clip(AudioClip clip, std::string name,
                                                   SimAudioOptions options = {});
  static std::unique_ptr<SimAudioSource> from_signal(std::unique_ptr<Signal> signal,
                                                     SimAudioOptions options = {});
  // "FILE.wav" or a signal spec (signal.h: "tone:440", "babble:7", ...).
  static Expected<std::unique_ptr<SimAudioSource>> from_spec(const std::string& spec,
                                                             SimAudioOptions options = {});
  ~SimAudioSource() override;

  // Frames of the converted clip (0 for signals); valid after open().
  std::size_t clip_frames() const { return converted_.frames(); }

 private:
  SimAudioSource(SimAudioOptions options, std::string name);
  Status do_open(const hal::AudioConfig& config) override;
  Expected<hal::AudioBlock> do_read(std::span<float> out, int64_t timeout_ns) override;
  void do_close() override {}
  std::string do_describe() const override;
  void fill(float* out, std::size_t frames, uint64_t position) const;

  SimAudioOptions options_;
  Clock* clock_;
  std::string name_;
  AudioClip original_;
  AudioClip converted_;
  std::unique_ptr<Signal> signal_;
  int64_t start_ns_ = 0;
  uint64_t position_ = 0;  // next stream frame to deliver
};

}  // namespace mt::sim
