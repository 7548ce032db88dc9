// Internal to mt_talker: where a voiceless stop's closure silence starts in an engine's own
// 16-bit output, shared by the engines that move a stop's start to it (speech_engine.h: "a
// voiceless stop starts where its closure silence starts"). Times are seconds from the first
// sample; `rate` is the samples' rate (Hz). Pure functions, thread-safe.
#pragma once

#include <cstdint>
#include <span>

namespace mt::talker::detail {

// RMS of samples [begin, end) as a fraction of full scale; 0 for an empty range.
double frame_rms(std::span<const short> s, int64_t begin, int64_t end);

// espeak-ng (speech.h, "How the timings relate"): the start of the silent run (1 ms frames
// below about -50 dBFS) just before a stop released at `release_s` (the burst may start up to
// 3 ms before it), at most 100 ms back and never before `lower_s`; release_s itself when that
// run is shorter than 10 ms.
double closure_start(std::span<const short> s, int rate, double release_s, double lower_s);

// flite (flite_engine.h, "How the timings relate"): a stop segment that starts at `start_s`
// while the previous sound is still decaying. The first 1 ms frame in [start_s, upper_s) from
// which the next 10 ms all lie 20 dB or more below the 40 ms before start_s; start_s itself
// when the audio there is already that quiet, or when no such run begins before upper_s (a
// flapped or unreleased stop).
double closure_onset(std::span<const short> s, int rate, double start_s, double upper_s);

}  // namespace mt::talker::detail
