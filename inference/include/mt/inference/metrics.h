// Evaluation metrics of MeshTalk outputs against ground truth (paper §4, MESHTALK.md
// "Metrics"), exactly as training/eval.py computes them, so that `meshtalk eval` (C++) and
// `python -m training.eval` agree:
//   lip error          per frame the maximum L2 error over the lip vertices, mean over frames
//   vertex error       mean L2 error over all vertices and frames
//   upper-face motion  per vertex the std over time of the output (sqrt of the summed
//                      per-coordinate population variances, per sequence, averaged over
//                      sequences) divided by the ground truth's, averaged over the upper-face
//                      vertices (mask > 0.5) whose ground-truth std is > 1e-3 mm
//   blink rate         blinks of the output / blinks of the ground truth
// Blinks: eyelid aperture a = mean of |p37-p41|, |p38-p40|, |p43-p47|, |p44-p46| (68-point
// landmarks), r = a / a(template); a blink starts when r < 0.5, the next one only after r has
// risen above 0.7 again.
// No libtorch here (target mt::metrics).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

namespace mt::inference {

// Mean eyelid aperture of one V×3 mesh (mm).
double eyelid_aperture(std::span<const float> mesh, std::span<const uint32_t, 68> landmarks);

// Blinks in a series of aperture ratios (hysteresis 0.5 / 0.7).
int count_blinks(std::span<const double> ratio, double close = 0.5, double reopen = 0.7);

struct MetricResult {
  double lip_error_mm = 0;
  double vertex_error_mm = 0;
  std::optional<double> upper_face_std_ratio;  // none without upper-face motion in the truth
  std::optional<double> blink_rate_ratio;      // none when the truth has no blink
  int64_t blinks = 0;
  int64_t frames = 0;
};

// Accumulates sequences of one mode (sampling with one seed, argmax, ...). The ground truth
// is an accumulator of its own, fed the truth as prediction.
class MetricAccumulator {
 public:
  MetricAccumulator(uint32_t vertex_count, std::vector<uint32_t> lip_vertices,
                    std::vector<float> upper_face_mask, std::array<uint32_t, 68> landmarks);

  // One sequence: pred and truth T×V×3, templ V×3 (all mm).
  void add(std::span<const float> pred, std::span<const float> truth, std::span<const float> templ);

  MetricResult result(const MetricAccumulator& truth) const;
  int64_t blinks() const { return blinks_; }
  int64_t frames() const { return frames_; }

 private:
  uint32_t v_;
  std::vector<uint32_t> lips_;
  std::vector<float> upper_;
  std::array<uint32_t, 68> landmarks_;
  double lip_sum_ = 0, vertex_sum_ = 0;
  int64_t frames_ = 0, blinks_ = 0, sequences_ = 0;
  std::vector<double> sd_sum_;  // per vertex, summed over sequences
};

// ---- mouth opening against the sound (issue 7: real speech, no ground-truth meshes) ----

// Inner-lip gap of one V×3 mesh at the mouth's centre: the distance between landmarks 62
// (upper inner lip) and 66 (lower), mm.
double mouth_opening(std::span<const float> mesh, std::span<const uint32_t, 68> landmarks);

// Loudness of 16 kHz mono audio per visual frame (`fps`): the RMS of the 1/fps window centred on
// the frame's time t/fps, in dB full scale (floor -100 dB). `frames` values.
std::vector<double> loudness_db(std::span<const float> audio, int sample_rate, int fps,
                                int64_t frames);

// How a mouth follows the sound: frames are "speech" when their loudness is within
// `speech_db` of the loudest frame, "silence" when more than `silence_db` below it (frames in
// between count for neither).
struct MouthFollowsSound {
  int64_t speech_frames = 0, silence_frames = 0;
  double open_speech_mm = 0;   // mean opening over the speech frames
  double open_silence_mm = 0;  // mean opening over the silence frames
  double correlation = 0;      // Pearson, opening against loudness (dB), all frames
};
MouthFollowsSound mouth_follows_sound(std::span<const double> opening_mm,
                                      std::span<const double> loudness_db,
                                      double speech_db = 20.0, double silence_db = 40.0);

// Mean of results over seeds as training/eval.py's _mean_dicts (optional values averaged over
// the seeds that have them).
MetricResult mean_results(std::span<const MetricResult> results);

}  // namespace mt::inference
