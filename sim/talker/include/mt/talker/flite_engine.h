// The flite speech engine of the synthetic talker (speech_engine.h): text → 16 kHz mono audio
// and phoneme timings with CMU flite 2.2's C library (Debian flite1-dev / libflite1) and its
// five compiled-in US English voices, each a recorded speaker (Voice::variant):
//   "awb"   Scottish male (clustergen, 16 kHz)
//   "kal"   US male, Ken Lenzo (diphone, 8 kHz)
//   "kal16" US male, Ken Lenzo (diphone, 16 kHz)
//   "rms"   US male (clustergen, 16 kHz)
//   "slt"   US female (clustergen, 16 kHz)
//
// How the timings relate to the audio (measured with flite 2.2: tests/talker/
// flite_engine_test.cpp, "VoicelessStopsStartAtTheClosureSilence"): each segment of flite's
// "Segment" relation ends at its feature "end", seconds from the first sample of the
// utterance's wave; a segment starts where the previous one ends. The phones are flite's CMU phone
// set, mapped with cmu_phone_symbol() (phonemes.h), with the stress of the segment's syllable
// (flite's lexicon gives 1 stressed, 0 unstressed; a stressed vowel gets Phoneme::stress 2, an
// unstressed one 0). A phone that has no mapping is an error naming it, never a silent guess.
// Voiceless stops and affricates (p t k ch): flite ends the segment before a stop where the
// previous sound starts to die away, so the stop's segment begins with the tail of that sound
// (longest for slt), then the closure silence, then the burst near its end. So Phoneme::start_s of
// such a stop (after a non-pause) is moved forward to the first millisecond from which the next 10
// ms lie 20 dB below the 40 ms before flite's boundary (at most 60 ms in; not moved when there is
// no such run, as for a flapped t), and the previous phoneme ends there. flite reports no separate
// event, so event_s == start_s throughout. Voiced stops keep flite's boundary. Each utterance
// starts and ends with flite's pause "pau". The wave is resampled to 16 kHz with sim::convert_clip
// (libsoxr, no delay: output sample k is input time k / 16000; kal's 8 kHz included), so times in
// seconds carry over unchanged; the timeline then tiles [0, duration] without gaps, pauses "_"
// merged, zero-length phonemes dropped (a word start they carried passes to the next phoneme),
// word_start on the first segment of each word (flite's "SylStructure": word → syllables →
// segments).
//
// Prosody (voices.h): rate_wpm sets flite's "duration_stretch" to 175 / rate_wpm (every voice);
// pitch sets "int_f0_target_mean" to the speaker's own mean f0 times 1 + (pitch - 50) / 100, and
// range sets "int_f0_target_stddev" to the speaker's own f0 deviation times range / 50 (0 is
// monotone). The speaker's own values are its clustergen model's f0_mean / f0_stddev (awb, rms,
// slt) or the diphone voice's own int_f0_target_* (kal, kal16). Limitation: rms's f0 comes from
// flite's spamf0 accent/phrase model, which ignores both features, so rms keeps its own pitch
// and range whatever the voice says (FliteSpeaker::controls_pitch is false); Voice::shift
// (speech_engine.h) still moves its pitch and formants. word_gap is espeak-ng's only (ignored).
//
// Threads and processes: flite keeps its voices, lexicon and error handler in globals,
// registering a voice is not thread-safe, and its clustergen voices draw excitation noise from
// the C library's rand(), so their samples depend on what the process synthesised before (and on
// any other rand() caller); and flite exit()s the process on some internal errors. So the
// process never synthesises with flite itself: the first flite_engine() call forks a
// single-threaded helper process (fork_server.h) that registers the five voices once, and each
// synthesize() call forks a worker from it that seeds rand() with a fixed value, synthesises one
// utterance, sends wave and segments back through a pipe and _exit()s. Every utterance thus
// starts from the same state: the same text and voice give the same samples byte for byte,
// whatever came before, and synthesize() may be called from several threads at once, each call
// on its own core. A flite error or crash ends the worker only (kInternal). Call flite_engine()
// before starting threads where you can (it forks the calling process once).
#pragma once

#include <span>

#include "mt/core/error.h"
#include "mt/talker/speech_engine.h"
#include "mt/talker/voices.h"

namespace mt::talker {

// What the engine knows of each speaker, in a fixed order (the order of speakers()).
struct FliteSpeaker {
  const char* name;    // Voice::variant
  const char* accent;  // informational, e.g. "en-us", "en-gb-scotland"
  Gender gender;
  int native_rate_hz;   // flite's output rate for this voice (resampled to 16 kHz)
  bool controls_pitch;  // Voice::pitch and Voice::range take effect (false for rms)
};
std::span<const FliteSpeaker> flite_speakers();

// The process-wide flite engine, made on first use (thread-safe; forks the helper process).
// Its synthesize() errors: kInvalidArgument (validate_voice(), a non-flite voice, empty text,
// text over 60 KiB), kNotFound naming the speaker and the package for an unknown speaker,
// kInternal (a phone flite emits has no inventory symbol, naming it; the worker or helper
// process failed; flite reported an error), kIo. The engine itself: kIo when the helper
// process cannot be started.
Expected<const SpeechEngine*> flite_engine();

}  // namespace mt::talker
