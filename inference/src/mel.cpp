#include "mt/inference/mel.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstring>
#include <numbers>
#include <sstream>
#include <utility>

#include "mt/core/json.h"

namespace mt::inference {
namespace {

std::string num(double v) {
  std::ostringstream s;
  s.precision(10);
  s << v;
  return s.str();
}

Error bad(const std::string& what) {
  return Error(Errc::kInvalidArgument, "mel settings: " + what);
}

// Triangle of band m at frequency f (see mel.h, "Filters"): rises linearly in Hz from
// edges[m] to 1 at edges[m+1], falls to 0 at edges[m+2] (torchaudio melscale_fbanks).
double triangle(const std::vector<double>& edges, size_t m, double f) {
  const double down = (f - edges[m]) / (edges[m + 1] - edges[m]);
  const double up = (edges[m + 2] - f) / (edges[m + 2] - edges[m + 1]);
  return std::max(0.0, std::min(down, up));
}

std::vector<double> band_edges_hz(const MelSettings& s) {
  // n_mels + 2 points equally spaced on the HTK mel scale from mel(f_min) to mel(f_max).
  const size_t n = static_cast<size_t>(s.n_mels) + 2;
  const double lo = hz_to_mel_htk(s.f_min);
  const double hi = hz_to_mel_htk(s.f_max);
  std::vector<double> edges(n);
  for (size_t i = 0; i < n; ++i) {
    const double mel = lo + (hi - lo) * static_cast<double>(i) / static_cast<double>(n - 1);
    edges[i] = mel_to_hz_htk(mel);
  }
  edges.front() = s.f_min;  // exact ends, free of round-trip error
  edges.back() = s.f_max;
  return edges;
}

Status validate_fields(const MelSettings& s) {
  if (s.sample_rate <= 0) {
    return bad("sample_rate " + std::to_string(s.sample_rate) + " must be positive");
  }
  if (s.win_length < 2 || s.win_length % 2 != 0) {
    return bad("win_length " + std::to_string(s.win_length) + " must be even and at least 2");
  }
  if (s.n_fft < 2 || s.n_fft > (1 << 20) || (s.n_fft & (s.n_fft - 1)) != 0) {
    return bad("n_fft " + std::to_string(s.n_fft) + " is not a power of two in [2, 1048576]");
  }
  if (s.n_fft < s.win_length) {
    return bad("n_fft " + std::to_string(s.n_fft) + " is smaller than win_length " +
               std::to_string(s.win_length));
  }
  if (s.hop <= 0) return bad("hop " + std::to_string(s.hop) + " must be positive");
  if (s.n_mels < 1) return bad("n_mels " + std::to_string(s.n_mels) + " must be at least 1");
  if (!std::isfinite(s.f_min) || s.f_min < 0.0) {
    return bad("f_min " + num(s.f_min) + " Hz must be finite and >= 0");
  }
  const double nyquist = s.sample_rate / 2.0;
  if (!std::isfinite(s.f_max) || s.f_max > nyquist) {
    return bad("f_max " + num(s.f_max) + " Hz is above the Nyquist frequency " + num(nyquist) +
               " Hz");
  }
  if (!(s.f_min < s.f_max)) {
    return bad("f_min " + num(s.f_min) + " Hz must be below f_max " + num(s.f_max) + " Hz");
  }
  if (!std::isfinite(s.log_offset) || s.log_offset <= 0.0) {
    return bad("log_offset " + num(s.log_offset) + " must be finite and positive");
  }
  return Status::Ok();
}

}  // namespace

// HTK mel scale: mel = 2595 * log10(1 + f / 700) (The HTK Book, §5.4, eq. 5.13).
double hz_to_mel_htk(double hz) { return 2595.0 * std::log10(1.0 + hz / 700.0); }
double mel_to_hz_htk(double mel) { return 700.0 * (std::pow(10.0, mel / 2595.0) - 1.0); }

std::string MelSettings::to_json() const {
  JsonObject o;
  o.add("sample_rate", sample_rate)
      .add("n_fft", n_fft)
      .add("win_length", win_length)
      .add("hop", hop)
      .add("n_mels", n_mels)
      .add("f_min", f_min)
      .add("f_max", f_max)
      .add("log_offset", log_offset)
      .add("window", "hann_periodic")
      .add("mel_scale", "htk")
      .add("norm", "none")
      .add("power", 2)
      .add("log", "ln(mel+log_offset)")
      .add("padding", "zeros_left")
      .add("frame_centre", "t*hop");
  return o.str();
}

Status validate(const MelSettings& settings) {
  MT_RETURN_IF_ERROR(validate_fields(settings));
  auto fb = MelFilterbank::create(settings);
  if (!fb.ok()) return fb.error();
  return Status::Ok();
}

// ---------------------------------------------------------------------------- filterbank

Expected<MelFilterbank> MelFilterbank::create(const MelSettings& s) {
  MT_RETURN_IF_ERROR(validate_fields(s));
  MelFilterbank fb;
  fb.n_mels_ = s.n_mels;
  fb.n_bins_ = s.n_fft / 2 + 1;
  fb.bin_hz_ = static_cast<double>(s.sample_rate) / static_cast<double>(s.n_fft);
  fb.edges_hz_ = band_edges_hz(s);
  fb.bands_.reserve(static_cast<size_t>(s.n_mels));
  for (size_t m = 0; m < static_cast<size_t>(s.n_mels); ++m) {
    Band band{0, 0, fb.weights_.size()};
    for (int k = 0; k < fb.n_bins_; ++k) {
      const double w = triangle(fb.edges_hz_, m, fb.bin_hz_ * k);
      if (w <= 0.0) {
        if (band.count > 0) break;  // past the band's single run of non-zero bins
        continue;
      }
      if (band.count == 0) band.first_bin = k;
      fb.weights_.push_back(static_cast<float>(w));
      ++band.count;
    }
    if (band.count == 0) {
      return bad("n_mels " + std::to_string(s.n_mels) + " is too many for n_fft " +
                 std::to_string(s.n_fft) + ": band " + std::to_string(m) + " (" +
                 num(fb.edges_hz_[m]) + " - " + num(fb.edges_hz_[m + 2]) +
                 " Hz) contains no FFT bin");
    }
    fb.bands_.push_back(band);
  }
  return fb;
}

float MelFilterbank::weight(int m, int k) const {
  const Band& b = bands_[static_cast<size_t>(m)];
  if (k < b.first_bin || k >= b.first_bin + b.count) return 0.0f;
  return weights_[b.offset + static_cast<size_t>(k - b.first_bin)];
}

void MelFilterbank::apply(std::span<const float> power, std::span<float> out) const {
  assert(static_cast<int>(power.size()) == n_bins_);
  assert(static_cast<int>(out.size()) == n_mels_);
  for (size_t m = 0; m < bands_.size(); ++m) {
    const Band& b = bands_[m];
    const float* w = weights_.data() + b.offset;
    const float* p = power.data() + b.first_bin;
    float acc = 0.0f;
    for (int i = 0; i < b.count; ++i) acc += w[i] * p[i];
    out[m] = acc;
  }
}

// ---------------------------------------------------------------------------- engine

Expected<MelEngine> MelEngine::create(const MelSettings& settings) {
  auto fb = MelFilterbank::create(settings);  // validates every field
  if (!fb.ok()) return fb.error();
  auto fft = RealFft::create(settings.n_fft);
  if (!fft.ok()) return fft.error();
  return MelEngine(settings, std::move(fft).value(), std::move(fb).value());
}

MelEngine::MelEngine(MelSettings settings, RealFft fft, MelFilterbank filterbank)
    : settings_(settings), fft_(std::move(fft)), filterbank_(std::move(filterbank)) {
  // Periodic Hann: w[j] = 0.5 - 0.5 cos(2 pi j / N), j < N (torch.hann_window(N, periodic=True)).
  const int n = settings_.win_length;
  window_.resize(static_cast<size_t>(n));
  for (int j = 0; j < n; ++j) {
    window_[static_cast<size_t>(j)] = static_cast<float>(
        0.5 - 0.5 * std::cos(2.0 * std::numbers::pi * static_cast<double>(j) / n));
  }
}

MelEngine::Scratch MelEngine::make_scratch() const {
  Scratch s;
  s.frame.assign(static_cast<size_t>(settings_.n_fft), 0.0f);
  s.spectrum.assign(static_cast<size_t>(fft_.bins()), {0.0f, 0.0f});
  s.power.assign(static_cast<size_t>(fft_.bins()), 0.0f);
  return s;
}

void MelEngine::compute_frame(std::span<const float> head, std::span<const float> tail,
                              Scratch& scratch, std::span<float> out) const {
  const size_t win = window_.size();
  assert(head.size() + tail.size() == win);
  // The windowed samples sit centred in the n_fft buffer, as in torch.stft; the rest of the
  // buffer is zero from make_scratch() and never written.
  float* frame = scratch.frame.data() + (scratch.frame.size() - win) / 2;
  const float* w = window_.data();
  for (size_t j = 0; j < head.size(); ++j) frame[j] = head[j] * w[j];
  frame += head.size();
  w += head.size();
  for (size_t j = 0; j < tail.size(); ++j) frame[j] = tail[j] * w[j];

  fft_.forward(scratch.frame, scratch.spectrum);
  for (size_t k = 0; k < scratch.power.size(); ++k) {
    const std::complex<float> x = scratch.spectrum[k];
    scratch.power[k] = x.real() * x.real() + x.imag() * x.imag();
  }
  filterbank_.apply(scratch.power, out);
  const float offset = static_cast<float>(settings_.log_offset);
  for (float& v : out) v = std::log(v + offset);
}

// ---------------------------------------------------------------------------- offline

Expected<MelSpectrogram> MelSpectrogram::create(const MelSettings& settings) {
  auto engine = MelEngine::create(settings);
  if (!engine.ok()) return engine.error();
  return MelSpectrogram(std::move(engine).value());
}

int64_t MelSpectrogram::frame_count(int64_t n_samples) const {
  const int64_t half = settings().win_length / 2;
  if (n_samples < half) return 0;
  return (n_samples - half) / settings().hop + 1;
}

Expected<MelFrames> MelSpectrogram::compute(std::span<const float> samples) const {
  for (size_t i = 0; i < samples.size(); ++i) {
    if (!std::isfinite(samples[i])) {
      return Error(Errc::kInvalidArgument,
                   "log-mel: sample " + std::to_string(i) + " is " + num(samples[i]));
    }
  }
  const MelSettings& s = settings();
  const int64_t n_frames = frame_count(static_cast<int64_t>(samples.size()));
  MelFrames frames;
  frames.n_mels = s.n_mels;
  frames.data.resize(static_cast<size_t>(n_frames * s.n_mels));
  MelEngine::Scratch scratch = engine_.make_scratch();
  // Frames whose window starts before sample 0 read zeros from a padded copy of the start.
  const int64_t half = s.win_length / 2;
  std::vector<float> padded(static_cast<size_t>(s.win_length), 0.0f);
  for (int64_t t = 0; t < n_frames; ++t) {
    const int64_t start = t * s.hop - half;
    std::span<const float> window;
    if (start >= 0) {
      window = samples.subspan(static_cast<size_t>(start), static_cast<size_t>(s.win_length));
    } else {
      std::fill(padded.begin(), padded.end(), 0.0f);
      const size_t zeros = static_cast<size_t>(-start);
      std::copy_n(samples.begin(), padded.size() - zeros,
                  padded.begin() + static_cast<ptrdiff_t>(zeros));
      window = padded;
    }
    engine_.compute_frame(
        window, {}, scratch,
        std::span<float>(frames.data)
            .subspan(static_cast<size_t>(t * s.n_mels), static_cast<size_t>(s.n_mels)));
  }
  return frames;
}

// ---------------------------------------------------------------------------- streaming

Expected<StreamingMel> StreamingMel::create(const MelSettings& settings) {
  auto engine = MelEngine::create(settings);
  if (!engine.ok()) return engine.error();
  return StreamingMel(std::move(engine).value());
}

StreamingMel::StreamingMel(MelEngine engine)
    : engine_(std::move(engine)),
      scratch_(engine_.make_scratch()),
      ring_(static_cast<size_t>(engine_.settings().win_length), 0.0f),
      out_(static_cast<size_t>(engine_.settings().n_mels), 0.0f) {
  reset();
}

void StreamingMel::reset() {
  std::fill(ring_.begin(), ring_.end(), 0.0f);  // samples before 0 are zeros
  pos_ = 0;
  samples_pushed_ = 0;
  next_frame_ = 0;
  next_frame_end_ = engine_.settings().win_length / 2;
}

size_t StreamingMel::memory_bytes() const {
  return sizeof(float) * (ring_.capacity() + out_.capacity() + scratch_.frame.capacity() +
                          scratch_.power.capacity()) +
         sizeof(std::complex<float>) * scratch_.spectrum.capacity();
}

size_t StreamingMel::absorb(const float* samples, size_t count) {
  const size_t n = std::min(count, static_cast<size_t>(next_frame_end_ - samples_pushed_));
  size_t done = 0;
  while (done < n) {
    const size_t run = std::min(n - done, ring_.size() - pos_);
    std::memcpy(ring_.data() + pos_, samples + done, run * sizeof(float));
    pos_ += run;
    if (pos_ == ring_.size()) pos_ = 0;
    done += run;
  }
  samples_pushed_ += static_cast<int64_t>(n);
  return n;
}

std::span<const float> StreamingMel::emit() {
  // The ring holds exactly samples [t*hop - win/2, t*hop + win/2); ring_[pos_] is the oldest.
  const std::span<const float> ring(ring_);
  engine_.compute_frame(ring.subspan(pos_), ring.first(pos_), scratch_, out_);
  ++next_frame_;
  next_frame_end_ += engine_.settings().hop;
  return out_;
}

int StreamingMel::push(std::span<const float> block, MelFrames& out) {
  if (out.n_mels == 0) out.n_mels = engine_.settings().n_mels;
  return push(block, [&out](int64_t, std::span<const float> frame) {
    out.data.insert(out.data.end(), frame.begin(), frame.end());
  });
}

}  // namespace mt::inference
