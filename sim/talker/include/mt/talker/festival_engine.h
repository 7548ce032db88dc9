// The festival speech engine of the synthetic talker (speech_engine.h): text → 16 kHz mono
// audio and phoneme timings from the Festival Speech Synthesis System (Debian's festival 2.5)
// and its recorded voices (Voice::variant is festival's voice name):
//   kal_diphone             festvox-kallpc16k   US male (Ken Lenzo), diphone (UniSyn), 16 kHz
//   ked_diphone             festvox-kdlpc16k    US male, diphone (UniSyn), 16 kHz
//   cmu_us_slt_arctic_hts   festvox-us-slt-hts  US female, HMM synthesis (hts_engine)
// speakers() lists every voice folder under /usr/share/festival/voices/<language>/.
//
// Process model: the engine drives the `festival` program, not festival-dev's library (which
// keeps one Scheme interpreter and all its state in globals: one voice at a time and no
// threads in a process). Each worker is a `festival --pipe` child process (posix_spawn, safe
// from a threaded process) that loads one voice once, at start, and then serves requests on
// its stdin, a socket: a small Scheme loop (festival_engine.cpp) synthesises, writes the wave
// to a private temporary file and the Segment relation (name, end, syllable stress, first of
// its word) as lines on stdout. Starting festival and loading a voice costs far more than
// synthesising a sentence with a diphone voice (see the README's measured table), so workers
// live as long as this process; they end when it does (their stdin closes).
//
// Threads: synthesize() may be called from any number of threads at once. Each speaker has a
// pool of workers, at most max(1, hardware threads) (capped at 8); a call takes an idle one
// (starting one when none is idle and the pool is not full, else waiting), uses it alone and
// puts it back. Errors: a worker that dies or does not answer within its time limit (30 s plus
// 20 ms per byte of text) is killed; the call fails with kInternal (kTimeout for the limit)
// naming the voice and the tail of festival's stderr, and the next call starts a new worker.
// A worker found dead before a request is replaced without an error.
//
// Determinism: every request sets every parameter it depends on (duration stretch, f0
// targets, hts_engine options) from the values the voice had when it was loaded, so a
// worker's output depends only on (text, voice): the same bytes whatever it synthesised
// before and whichever worker of the pool serves the call (tests/talker/festival_engine_test).
//
// How the timings relate to the audio (measured with festival 2.5 and the three voices,
// tests/talker/festival_engine_test.cpp): each Segment's "end" is in seconds from the first
// sample of the wave festival returns; segments tile the utterance from 0, starting with a
// "pau" (about 0.2 s); the wave runs on a few tens of milliseconds after the last "end" (the
// last pause is extended to the end). Phones are festival's US "radio" set, mapped with
// cmu_phone_symbol() (pau, h#, brth are "_"; an unknown phone fails the call with kInternal
// naming it). Stress: the syllable's "stress" feature (festival's lexicon: 1 primary, 2
// secondary) becomes Phoneme::stress 2 and 1, vowels and syllabic consonants only; a
// segment is a word start when it is the first of its syllable and that syllable the first
// of its word (the SylStructure relation). A voice that is not 16 kHz (the HTS voice writes
// 32 kHz here) is resampled with sim::convert_clip (libsoxr, no delay), so times carry over.
//   Voiceless stops (p t k ch): festival's stop segments already contain the closure (unlike
// espeak-ng's, whose phoneme starts at the release), but their boundary lies mostly a little
// before the closure silence (the stop's segment starts with the fade of the previous sound),
// sometimes after it. So Phoneme::start_s is moved to the start of the silence itself: the
// point nearest festival's boundary, within 40 ms (the previous phoneme and the stop each
// kept at least 10 ms long), where the next 10 ms are quieter than a fifth of the previous
// phoneme's level and the 5 ms before are not. Found nowhere, or after a pause, the boundary
// stays. event_s keeps festival's boundary, clamped into [start_s, end_s] (so a stop moved
// later has event_s == start_s).
//
// Prosody from the Voice (voices.h), set per request:
//   * rate: diphone voices multiply their own Duration_Stretch (1.1 for kal and ked) by
//     175 / rate_wpm; the HTS voice passes hts_engine's speed option "-r" rate_wpm / 175
//     (festival's Duration_Stretch does not reach hts_engine).
//   * pitch and range, diphone voices (Int_Targets_LR): int_lr_params' target_f0_mean is the
//     voice's own times (1 + (pitch - 50) / 100), target_f0_std the voice's own times
//     range / 50 and the same pitch factor (range 0 is monotone); int_simple_params likewise
//     for a voice that uses those.
//   * pitch and range, HTS voice: not supported: hts_engine as festival 2.5 drives it takes
//     no f0 option (measured: "-fm" changes nothing), so they are ignored (logged once per
//     speaker); Voice::shift (speech_engine.h) moves the pitch of any engine's voice.
#pragma once

#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/talker/speech_engine.h"

namespace mt::talker {

// The Debian package that installs festival's voice `speaker` ("festvox-kallpc16k" for
// kal_diphone, ...); "" for a voice this file does not know.
std::string festival_voice_package(const std::string& speaker);

// The process-wide festival engine, made on first use (thread-safe). kNotFound naming the
// package `festival` when the festival program is not installed.
Expected<const SpeechEngine*> festival_engine();

}  // namespace mt::talker
