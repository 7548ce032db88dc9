// Sample-format conversion, down-mixing and resampling shared by the audio back ends, so that
// every back end delivers the same thing: interleaved float32 at the rate and channel count
// asked for (audio_source.h, "Format").
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"

namespace mt::hal {

// Device-side sample formats the back ends negotiate (little-endian, interleaved).
enum class SampleFormat { kS16, kS32, kFloat32 };
const char* sample_format_name(SampleFormat format);
std::size_t sample_format_bytes(SampleFormat format);

// Converts `samples` values of `format` at `in` to float in [-1, 1].
void to_float(SampleFormat format, const void* in, std::size_t samples, float* out);

// Down-mixes interleaved `in_channels` audio to `out_channels`: to 1 by averaging, or copies
// when the counts are equal. Other combinations are rejected by make_converter().
void downmix(const float* in, std::size_t frames, int in_channels, int out_channels, float* out);

// Streaming resampler (libsoxr, high quality, linear phase). Output frame k corresponds to
// input time k / out_rate: soxr holds samples back rather than shifting them.
class Resampler {
 public:
  static Expected<std::unique_ptr<Resampler>> create(double in_rate, double out_rate, int channels);
  ~Resampler();
  Resampler(const Resampler&) = delete;
  Resampler& operator=(const Resampler&) = delete;
  // Resamples `frames` interleaved input frames and appends the output to `out`.
  Status process(const float* in, std::size_t frames, std::vector<float>& out);
  // Appends what the filter still holds (end of stream).
  Status flush(std::vector<float>& out);
  // Forgets all state (after a discontinuity).
  void clear();

 private:
  Resampler() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int channels_ = 1;
  double ratio_ = 1.0;
};

// Everything between a device block and the caller of AudioSource::read(): float blocks of
// the device's rate and channels go in with the capture time of their first frame; the
// requested rate and channels come out with the capture time and stream position of the
// first frame pulled. Single-threaded.
class CaptureConverter {
 public:
  static Expected<std::unique_ptr<CaptureConverter>> create(int in_rate, int in_channels,
                                                            int out_rate, int out_channels);
  // Appends `frames` device frames captured from `capture_ns` on.
  Status push(const float* interleaved, std::size_t frames, int64_t capture_ns);
  // `lost_device_frames` were dropped before the next push (an overrun): queued output is
  // dropped too, the resampler restarts and the stream position jumps by the lost time.
  // Returns the output frames lost in all.
  uint64_t discontinuity(uint64_t lost_device_frames);
  // Output frames ready to pull.
  std::size_t available() const { return (fifo_.size() - read_) / static_cast<std::size_t>(out_channels_); }
  // Moves up to out.size() / out_channels frames into `out`; returns the count and sets the
  // first frame's capture time and position.
  std::size_t pull(std::span<float> out, int64_t* capture_ns, uint64_t* position);
  void reset();

 private:
  CaptureConverter() = default;
  int in_rate_ = 0, in_channels_ = 0, out_rate_ = 0, out_channels_ = 0;
  std::unique_ptr<Resampler> resampler_;  // null when the rates are equal
  std::vector<float> mixed_;              // scratch: one device block down-mixed
  std::vector<float> fifo_;               // output samples not yet pulled
  std::size_t read_ = 0;                  // index of the first unpulled sample in fifo_
  uint64_t out_frames_pulled_ = 0;        // output frames pulled since the last restart
  uint64_t position_base_ = 0;            // stream position of the first output after restart
  uint64_t in_frames_since_restart_ = 0;  // device frames pushed since the last restart
  int64_t anchor_capture_ns_ = 0;         // capture time of device frame `anchor_frame_`
  uint64_t anchor_frame_ = 0;             // device frame index (since restart) of the anchor
  int64_t last_capture_ns_ = 0;           // capture time last pulled (kept non-decreasing)
};

}  // namespace mt::hal
