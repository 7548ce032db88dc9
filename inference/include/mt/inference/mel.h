// Log-mel front end of the audio encoder (MESHTALK.md, "Model": log-mel, 80 bands, 10 ms hop,
// 800-sample window, 1024-point FFT). Offline (MelSpectrogram) and streaming (StreamingMel)
// give the same frames bit for bit, because both run the same per-frame code on the same
// 800 samples.
//
// ============================== THE SPECIFICATION ==============================
// training/ must reproduce this exactly; the model's meta.json carries the settings
// (MelSettings::to_json). With the defaults:
//
//  Input     x[n]: 16 kHz mono float32 samples, nominally in [-1, 1]; no pre-emphasis, no
//            dithering, no DC removal, no scaling. x[n] = 0 for n < 0.
//  Window    periodic Hann of win_length = 800:  w[j] = 0.5 - 0.5*cos(2*pi*j/800), j < 800
//            (torch.hann_window(800, periodic=True)).
//  Framing   frame t (t = 0, 1, 2, ...) is centred on sample t*hop, hop = 160 (10 ms):
//            it covers samples s = t*hop - 400 + j, j = 0 .. 799, i.e.
//            [t*hop - win_length/2, t*hop + win_length/2). Samples before 0 are zeros
//            (constant padding on the left, never reflect), so frame 0 is half zeros.
//  FFT input the 800 windowed samples x[s]*w[j] placed at offset (n_fft - win_length)/2 =
//            112 of a 1024-sample buffer that is zero elsewhere (what torch.stft does for
//            win_length < n_fft).
//  Spectrum  P[k] = |X[k]|^2, X = unscaled real DFT (numpy/torch rfft convention),
//            k = 0 .. n_fft/2 (513 bins), bin k at frequency k*sample_rate/n_fft.
//  Mel scale HTK: mel(f) = 2595*log10(1 + f/700), f(mel) = 700*(10^(mel/2595) - 1)
//            (Young et al., The HTK Book, §5.4; torchaudio mel_scale="htk").
//  Filters   n_mels + 2 = 82 edge points equally spaced in mel from mel(f_min) to
//            mel(f_max), f_min = 55 Hz, f_max = 8000 Hz; c_i = f(edge_i) in Hz, i = 0..81
//            (c_0 = f_min and c_81 = f_max exactly).
//            Filter m (m = 0..79) is the triangle, linear in Hz, with lower edge c_m, peak
//            1 at c_{m+1}, upper edge c_{m+2}:
//              H_m(f) = max(0, min((f - c_m)/(c_{m+1} - c_m), (c_{m+2} - f)/(c_{m+2} - c_{m+1})))
//            evaluated at the bin frequencies; no area normalisation (torchaudio
//            melscale_fbanks(norm=None, mel_scale="htk"), computed here in double).
//  Mel       M[m] = sum_k H_m(f_k) * P[k].
//  Log       L[m] = ln(M[m] + log_offset), log_offset = 1e-6 (natural log). Digital silence
//            gives ln(1e-6) = -13.8155 in every band.
//  Frames    offline, N samples give frames t = 0 .. floor((N - win_length/2)/hop), i.e.
//            every frame whose window lies entirely in the input (none if N < 400). This is
//            the first frames of torchaudio.transforms.MelSpectrogram(sample_rate=16000,
//            n_fft=1024, win_length=800, hop_length=160, f_min=55, f_max=8000, n_mels=80,
//            window_fn=torch.hann_window, power=2.0, center=True, pad_mode="constant",
//            norm=None, mel_scale="htk") followed by torch.log(mel + 1e-6); torchaudio's
//            trailing frames, which need zeros after the end, are not produced.
//            Output layout: row-major T x n_mels float32, band 0 = lowest frequency.
//  Latency   frame t needs samples up to t*hop + win_length/2 - 1, so it is complete
//            win_length/2 = 400 samples = 25 ms after its centre (the "mel window
//            half-width" of DESIGN.md's latency budget).
//
// Why f_min = 55 Hz rather than 0: it keeps bins 0..3 (0 - 47 Hz) out of every band, so a
// microphone's DC offset and rumble, which training audio does not have, barely reach the
// features (a Hann window's main lobe is +-2.56 bins = +-40 Hz wide here); speech
// fundamentals start above 60 Hz. Why ln(M + 1e-6) rather than ln(max(M, 1e-10)): the
// offset sits near the PCM16 quantisation noise floor (about 1e-7 per band), so digital
// silence in training data and a real microphone's noise give similar features, and the
// floor is smooth.
// ================================================================================
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "mt/core/error.h"
#include "mt/inference/fft.h"

namespace mt::inference {

// HTK mel scale (see the specification above).
double hz_to_mel_htk(double hz);
double mel_to_hz_htk(double mel);

// The settings that define the features. The window (periodic Hann), mel scale (HTK),
// filter normalisation (none), power (2) and log (natural) are fixed and not settings.
struct MelSettings {
  int sample_rate = 16000;  // Hz
  int n_fft = 1024;         // power of two >= win_length
  int win_length = 800;     // samples, even
  int hop = 160;            // samples between frame centres
  int n_mels = 80;
  double f_min = 55.0;       // Hz, lower edge of band 0
  double f_max = 8000.0;     // Hz, upper edge of the last band, <= sample_rate / 2
  double log_offset = 1e-6;  // L = ln(M + log_offset)

  // Samples from a frame's centre to the last sample it needs, plus one: win_length / 2.
  int lookahead_samples() const { return win_length / 2; }

  // The settings as a JSON object for meta.json, including the fixed conventions, e.g.
  // {"sample_rate":16000,...,"window":"hann_periodic","mel_scale":"htk","norm":"none",
  //  "power":2,"log":"ln(mel+log_offset)","padding":"zeros_left","frame_centre":"t*hop"}.
  std::string to_json() const;

  bool operator==(const MelSettings&) const = default;
};

// Checks every field; kInvalidArgument naming the first bad field and its value. Also
// rejects settings in which some mel band contains no FFT bin (too many bands for n_fft).
Status validate(const MelSettings& settings);

// The triangular HTK filterbank of the specification. Weights are computed in double and
// stored as float, sparsely (each band's run of non-zero bins).
class MelFilterbank {
 public:
  static Expected<MelFilterbank> create(const MelSettings& settings);

  int n_mels() const { return n_mels_; }
  int n_bins() const { return n_bins_; }
  // Edges of band m, in Hz: lower_hz(m) = c_m, centre_hz(m) = c_{m+1}, upper_hz(m) = c_{m+2}.
  double lower_hz(int m) const { return edges_hz_[static_cast<size_t>(m)]; }
  double centre_hz(int m) const { return edges_hz_[static_cast<size_t>(m) + 1]; }
  double upper_hz(int m) const { return edges_hz_[static_cast<size_t>(m) + 2]; }
  double bin_hz(int k) const { return bin_hz_ * k; }
  // Weight of bin k in band m (0 outside the band's run).
  float weight(int m, int k) const;

  // out[m] = sum_k weight(m, k) * power[k]. power: n_bins(), out: n_mels(). No allocation.
  void apply(std::span<const float> power, std::span<float> out) const;

 private:
  struct Band {
    int first_bin;
    int count;
    size_t offset;  // into weights_
  };
  int n_mels_ = 0;
  int n_bins_ = 0;
  double bin_hz_ = 0.0;
  std::vector<double> edges_hz_;  // n_mels + 2
  std::vector<Band> bands_;
  std::vector<float> weights_;
};

// T x n_mels log-mel frames, row-major.
struct MelFrames {
  int n_mels = 0;
  std::vector<float> data;  // n_frames() * n_mels values

  int64_t n_frames() const { return n_mels == 0 ? 0 : static_cast<int64_t>(data.size()) / n_mels; }
  std::span<const float> frame(int64_t t) const {
    return std::span<const float>(data).subspan(static_cast<size_t>(t * n_mels),
                                                static_cast<size_t>(n_mels));
  }
};

// The per-frame computation shared by the offline and streaming paths.
class MelEngine {
 public:
  // Buffers one frame computation needs; reused so the hot path allocates nothing.
  struct Scratch {
    std::vector<float> frame;                   // n_fft
    std::vector<std::complex<float>> spectrum;  // n_fft/2 + 1
    std::vector<float> power;                   // n_fft/2 + 1
  };

  static Expected<MelEngine> create(const MelSettings& settings);
  const MelSettings& settings() const { return settings_; }
  const MelFilterbank& filterbank() const { return filterbank_; }
  const std::vector<float>& window() const { return window_; }
  Scratch make_scratch() const;

  // `head` then `tail` are the win_length consecutive samples of one frame, oldest first
  // (two pieces so a ring buffer can be passed without copying); out gets n_mels values.
  void compute_frame(std::span<const float> head, std::span<const float> tail, Scratch& scratch,
                     std::span<float> out) const;

 private:
  MelEngine(MelSettings settings, RealFft fft, MelFilterbank filterbank);
  MelSettings settings_;
  RealFft fft_;
  MelFilterbank filterbank_;
  std::vector<float> window_;  // win_length, periodic Hann
};

// Whole-utterance log-mel. compute() is const and thread-safe (it allocates its own
// scratch), for files, training-side checks and tests.
class MelSpectrogram {
 public:
  static Expected<MelSpectrogram> create(const MelSettings& settings = {});
  const MelSettings& settings() const { return engine_.settings(); }
  const MelFilterbank& filterbank() const { return engine_.filterbank(); }

  // Number of frames compute() gives for n samples: floor((n - win_length/2)/hop) + 1, or 0
  // when n < win_length/2.
  int64_t frame_count(int64_t n_samples) const;

  // kInvalidArgument (naming the index) if a sample is NaN or infinite.
  Expected<MelFrames> compute(std::span<const float> samples) const;

 private:
  explicit MelSpectrogram(MelEngine engine) : engine_(std::move(engine)) {}
  MelEngine engine_;
};

// Streaming log-mel: push blocks of any size, get each frame as soon as its last sample
// has arrived (25 ms after its centre with the defaults). Frame t equals MelSpectrogram's
// frame t for the same samples, for any partition into blocks.
//
// Memory: a ring of exactly win_length samples plus fixed scratch, all allocated by
// create(); push() and reset() allocate nothing (the MelFrames overload of push() appends to
// the caller's vector, which allocates only if its capacity is exceeded).
// Threads: not thread-safe; one inference thread owns it. No system calls, no locks.
// Samples are not checked: a NaN or Inf makes the frames whose window covers it (at most
// ceil(win_length/hop) = 5) non-finite, after which output is clean again.
class StreamingMel {
 public:
  static Expected<StreamingMel> create(const MelSettings& settings = {});
  const MelSettings& settings() const { return engine_.settings(); }

  // Appends block to the stream and calls on_frame(t, log_mel) for every frame completed by
  // it, in order; log_mel has n_mels values and is valid only during the call.
  // on_frame: void(int64_t t, std::span<const float> log_mel). Returns the frames emitted.
  template <typename OnFrame>
  int push(std::span<const float> block, OnFrame&& on_frame);

  // Same, appending completed frames to `out` (whose n_mels is set if 0).
  int push(std::span<const float> block, MelFrames& out);

  // Starts a new utterance: history zeroed, sample and frame counters back to 0.
  void reset();

  int64_t samples_pushed() const { return samples_pushed_; }
  int64_t frames_emitted() const { return next_frame_; }
  // Samples kept as history: always win_length, independent of how much was pushed.
  size_t buffered_samples() const { return ring_.size(); }
  // Bytes held by all internal buffers; constant after create().
  size_t memory_bytes() const;

 private:
  explicit StreamingMel(MelEngine engine);
  // Copies up to `count` samples into the ring; returns how many were taken before the
  // next frame became complete.
  size_t absorb(const float* samples, size_t count);
  bool frame_ready() const { return samples_pushed_ == next_frame_end_; }
  // Computes the completed frame into out_ and advances the frame counter.
  std::span<const float> emit();

  MelEngine engine_;
  MelEngine::Scratch scratch_;
  std::vector<float> ring_;  // the last win_length samples; ring_[pos_] is the oldest
  std::vector<float> out_;   // n_mels
  size_t pos_ = 0;
  int64_t samples_pushed_ = 0;
  int64_t next_frame_ = 0;
  int64_t next_frame_end_ = 0;  // samples_pushed_ value at which next_frame_ is complete
};

template <typename OnFrame>
int StreamingMel::push(std::span<const float> block, OnFrame&& on_frame) {
  int emitted = 0;
  const float* p = block.data();
  size_t left = block.size();
  while (left > 0) {
    const size_t taken = absorb(p, left);
    p += taken;
    left -= taken;
    if (frame_ready()) {
      const int64_t t = next_frame_;
      on_frame(t, emit());
      ++emitted;
    }
  }
  return emitted;
}

}  // namespace mt::inference
