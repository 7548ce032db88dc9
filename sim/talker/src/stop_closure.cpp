#include "stop_closure.h"

#include <algorithm>
#include <cmath>

namespace mt::talker::detail {

double frame_rms(std::span<const short> s, int64_t begin, int64_t end) {
  begin = std::max<int64_t>(begin, 0);
  end = std::min<int64_t>(end, static_cast<int64_t>(s.size()));
  double acc = 0.0;
  for (int64_t i = begin; i < end; ++i) acc += static_cast<double>(s[i]) * s[i];
  return end > begin ? std::sqrt(acc / static_cast<double>(end - begin)) / 32768.0 : 0.0;
}

double closure_start(std::span<const short> s, int rate, double release_s, double lower_s) {
  const int64_t frame = rate / 1000;           // 1 ms
  constexpr double kSilent = 100.0 / 32768.0;  // about -50 dBFS
  constexpr double kMaxClosure = 0.100;
  constexpr double kMinClosure = 0.010;
  const auto total = static_cast<int64_t>(s.size());
  int64_t pos = std::min<int64_t>(std::llround(release_s * rate), total);
  const int64_t lower =
      std::max<int64_t>(0, std::llround(std::max(lower_s, release_s - kMaxClosure) * rate));
  // The burst may start a few samples before the reported millisecond.
  for (int k = 0; k < 3 && pos - frame >= lower && frame_rms(s, pos - frame, pos) >= kSilent; ++k) {
    pos -= frame;
  }
  const int64_t run_end = pos;
  while (pos - frame >= lower && frame_rms(s, pos - frame, pos) < kSilent) pos -= frame;
  if (static_cast<double>(run_end - pos) < kMinClosure * rate) return release_s;
  return static_cast<double>(pos) / rate;
}

double closure_onset(std::span<const short> s, int rate, double start_s, double upper_s) {
  const int64_t frame = std::max(1, rate / 1000);  // 1 ms
  const int64_t run = 10 * frame;
  const int64_t start = std::llround(start_s * rate);
  const int64_t upper =
      std::min<int64_t>(std::llround(upper_s * rate), static_cast<int64_t>(s.size()) - run);
  const double quiet = 0.1 * frame_rms(s, start - 40 * frame, start);  // -20 dB
  auto quiet_run_at = [&](int64_t pos) {
    for (int64_t f = pos; f < pos + run; f += frame) {
      if (frame_rms(s, f, f + frame) >= quiet) return false;
    }
    return true;
  };
  if (quiet <= 0.0 || start >= upper || quiet_run_at(start)) return start_s;
  for (int64_t pos = start + frame; pos < upper; pos += frame) {
    if (quiet_run_at(pos)) return static_cast<double>(pos) / rate;
  }
  return start_s;
}

}  // namespace mt::talker::detail
