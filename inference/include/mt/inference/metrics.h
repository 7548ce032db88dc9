// Evaluation metrics of MeshTalk outputs against ground truth (paper §4, MESHTALK.md
// "Metrics"), exactly as training/eval.py computes them, so that `meshtalk-lab eval` (C++) and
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
#include <string>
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

// ---- lips on aligned phones (issue 16 §3: `meshtalk-lab eval-real`, real recordings) ----
// The lips of a mesh sequence measured on the phones of a forced alignment, with the ICT
// landmarks (68-point scheme; 48-59 outer lip contour, 60-67 inner). Phones are the CMU
// dictionary's, lower case without stress ("p", "aa"); any other label ("sil") is ignored.
//
// Per frame (lip_shape):
//   gap      the smallest inner-lip gap: min of |61-67|, |62-66|, |63-65| (upper inner lip
//            against the lower, left of centre, centre, right of centre)
//   opening  the inner-lip opening at the centre, |62-66| (as `animate --mouth`)
//   width    the mouth-corner distance, |48-54|
// Mesh frame t shows time t / fps. A phone [start, end) covers the frames whose time is in it
// (the nearest frame when it falls between two); "±1 frame" widens that by a frame each side.
// Per phone, by class:
//   /p b m/ (bilabial)     smallest gap over the phone ±1 frame. CLOSED when it is
//                          <= closed_mm AND the lips open to at least closed_mm + release_mm
//                          within release_window_s of the phone (a closure is a movement: the
//                          ICT neutral mouth is shut, gap 0.8 mm, so without the second
//                          condition a face that never moves would close on every bilabial)
//   /aa ae ah ao aw ay/    mean opening over the phone (open vowels)
//   /uw ow w/, /iy eh/     mean width over the phone (rounded, spread)
//   /f v/                  smallest gap over the phone ±1 frame (lower lip to the upper teeth)
// Results pool the phones of every recording added (not a mean of per-recording numbers).
struct LipShape {
  double gap_mm = 0, opening_mm = 0, width_mm = 0;
};
LipShape lip_shape(std::span<const float> mesh, std::span<const uint32_t, 68> landmarks);

struct PhoneSpan {
  std::string phone;
  double start_s = 0, end_s = 0;
};

struct LipCheckOptions {
  double closed_mm = 1.5;          // a bilabial's smallest gap at most this: the lips touch
  double release_mm = 1.0;         // ... and they open this much more nearby
  double release_window_s = 0.15;  // "nearby": this long before the phone and after it
};

struct LipCheck {
  int64_t frames = 0, phones = 0;  // phones: non-silent aligned phones
  int64_t bilabials = 0, closed = 0, low_gap = 0, open_vowels = 0, rounded = 0, spread = 0,
          fv = 0;
  // Empty when the class has no phone.
  std::optional<double> closure_rate;   // closed / bilabials
  std::optional<double> low_gap_rate;   // bilabials with gap <= closed_mm, moving or not
  std::optional<double> gap_median_mm;  // median smallest gap over the bilabials
  std::optional<double> open_vowel_mm;  // mean opening over the open vowels
  std::optional<double> contrast_mm;    // open_vowel_mm - gap_median_mm
  std::optional<double> rounded_width_mm, spread_width_mm;
  std::optional<double> rounding_ratio;  // rounded / spread width (< 1: rounding narrows)
  std::optional<double> fv_gap_mm;       // mean smallest gap over /f v/
  std::optional<double> fv_open_ratio;   // fv_gap_mm / open_vowel_mm (< 1: the lip rises)
};

class LipCheckAccumulator {
 public:
  explicit LipCheckAccumulator(LipCheckOptions options = {}) : options_(options) {}
  // One recording: its frames' shapes (frame t at t / fps s) and its aligned phones. Phones
  // past the last frame are not measured (nor counted).
  void add(std::span<const LipShape> frames, int fps, std::span<const PhoneSpan> phones);
  LipCheck result() const;

 private:
  LipCheckOptions options_;
  int64_t frames_ = 0, phones_ = 0, closed_ = 0, low_gap_ = 0;
  std::vector<double> bilabial_gap_, open_, rounded_, spread_, fv_;
};

// One recording on its own.
LipCheck lip_check(std::span<const LipShape> frames, int fps, std::span<const PhoneSpan> phones,
                   const LipCheckOptions& options = {});

// Mean of results over seeds as training/eval.py's _mean_dicts (optional values averaged over
// the seeds that have them).
MetricResult mean_results(std::span<const MetricResult> results);

}  // namespace mt::inference
