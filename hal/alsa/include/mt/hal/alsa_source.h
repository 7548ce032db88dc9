// ALSA capture back end of AudioSource (alsa-lib). Contract: audio_source.h.
//
// Any PCM name works ("default", "hw:1,0", "plughw:CARD=USB,DEV=0", a name defined in an ALSA
// configuration file). The device is opened non-blocking and every wait is bounded, so read()
// never blocks past its timeout. Negotiation: interleaved access, the first of
// AlsaOptions::formats the device accepts, the nearest rate and channel count to those asked
// for (or to device_rate / device_channels when set); down-mixing to mono and resampling to the
// requested rate happen in hal's CaptureConverter.
//
// Recovery inside read():
//   -EPIPE (overrun)      prepare + start, count the lost frames (the time from the end of
//                         the last frame read to the restart), return kOverrun once.
//   -ESTRPIPE (suspend)   snd_pcm_resume, at most resume_retries times 10 ms apart (so at
//                         most resume_retries × 10 ms past the read's timeout), then
//                         prepare + start. Time spent suspended does not show in positions.
//   -ENODEV / -EBADFD /   close the PCM, state kUnavailable, return kDeviceGone
//   -ENOTTY / -EIO        ("microphone unavailable"); later reads reopen it with exponential
//                         backoff (reopen_initial_ns doubling up to reopen_max_ns). A device
//                         that returns in the same format continues the stream's positions,
//                         jumping over the time it was away; in another format they restart.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "mt/hal/audio_convert.h"
#include "mt/hal/audio_source.h"

namespace mt::hal {

struct AlsaOptions {
  std::string pcm = "default";
  // Sample formats to try, in order of preference.
  std::vector<SampleFormat> formats = {SampleFormat::kS16, SampleFormat::kS32,
                                       SampleFormat::kFloat32};
  int device_rate = 0;      // 0: ask the device for the requested rate
  int device_channels = 0;  // 0: ask the device for the requested channel count
  // ALSA configuration file to resolve the PCM name in, instead of the system's
  // (snd_pcm_open_lconf). Empty: the system configuration (and ALSA_CONFIG_PATH).
  std::string config_file;
  // open() succeeds even if the device is absent: state kUnavailable, reads reopen it.
  bool wait_for_device = false;
  int64_t reopen_initial_ns = 100'000'000;
  int64_t reopen_max_ns = 5'000'000'000;
  int resume_retries = 10;
};

// The negotiated device side, for logs and tests.
struct AlsaDeviceFormat {
  SampleFormat format = SampleFormat::kS16;
  int rate = 0;
  int channels = 0;
  unsigned long period_frames = 0;
  unsigned long buffer_frames = 0;
};

class AlsaSource final : public AudioSource {
 public:
  explicit AlsaSource(AlsaOptions options);
  ~AlsaSource() override;
  // Valid while running.
  const AlsaDeviceFormat& device_format() const { return device_; }
  // Device reopen attempts since open(), for tests and statistics.
  uint64_t reopen_attempts() const { return reopen_attempts_; }

 private:
  struct Pcm;
  Status do_open(const AudioConfig& config) override;
  Expected<AudioBlock> do_read(std::span<float> out, int64_t timeout_ns) override;
  void do_close() override;
  std::string do_describe() const override;

  Status open_device();
  void close_device();
  Expected<AudioBlock> device_gone(const std::string& why);
  Status recover_overrun(uint64_t* lost_out);
  Status resume_after_suspend();
  long capture_available();

  AlsaOptions options_;
  AlsaDeviceFormat device_;
  std::unique_ptr<Pcm> pcm_;
  std::unique_ptr<CaptureConverter> converter_;
  std::vector<unsigned char> raw_;  // one device read, device format
  std::vector<float> floats_;       // the same, as float
  int64_t next_reopen_ns_ = 0;
  int64_t reopen_backoff_ns_ = 0;
  uint64_t reopen_attempts_ = 0;
};

}  // namespace mt::hal
