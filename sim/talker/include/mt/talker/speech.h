// The espeak-ng speech engine of the synthetic talker (speech_engine.h): text → 16 kHz mono
// audio and phoneme timings, with espeak-ng's C library (1.51, classic espeak_* API).
//
// How the timings relate to the audio (measured with espeak-ng 1.51, see
// tests/talker/speech_test.cpp "StopClosureLinesUpWithSilence"): espeak-ng synthesises at
// 22050 Hz and reports each phoneme with audio_position in whole milliseconds from the first
// sample of the utterance's audio (events arrive with the 200 ms audio chunks, so the position,
// not the delivery, is what counts): the point where that phoneme's own sound starts. Two
// things matter for a face:
//   * a voiceless stop (p t k, and tS) is reported at its release (burst); espeak-ng puts the
//     closure, 20-60 ms of silence, before that position, inside the previous phoneme's span.
//     (Its word event, when the stop starts a word, is at the start of that silence.) So
//     Phoneme::start_s of a stop or affricate is moved back to the start of the silent run in
//     the audio just before the release (at most 100 ms, and never leaving the previous
//     phoneme less than 10 ms); event_s keeps espeak-ng's position. Voiced stops (b d g) are
//     reported at their closure, which espeak-ng voices, and are not moved.
//   * the first phoneme event comes after a short lead-in of silence, and the last phoneme is
//     followed by espeak-ng's end-of-clause pause.
// The 16 kHz audio is resampled with hal::Resampler (libsoxr, linear phase, no delay: output
// sample k is input time k / 16000), so times in seconds carry over unchanged.
//
// Pauses are explicit: the phonemes tile [0, duration] without gaps; every pause (lead-in,
// comma, word gap, end of utterance) is a phoneme with symbol "_". Consecutive pauses are
// merged, phonemes of zero length are dropped.
//
// Threads and processes: espeak-ng keeps its state in globals, and its output depends on what
// it synthesised before (wave-generator phase, echo buffer, noise generator). So the process
// initialises espeak-ng once (guarded by a mutex) and never synthesises in itself: each
// synthesize() call forks a child that selects the voice, synthesises and writes samples and
// events back through a pipe, then exits. Every utterance therefore starts from the same
// state and the same text and voice give the same samples byte for byte, whatever came before;
// and synthesize() may be called from several threads at once (each call has its own child),
// which is how a dataset writer uses more than one core. Cost: one fork per utterance
// (about a millisecond). The child calls only espeak-ng, write() and _exit().
#pragma once

#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/talker/speech_engine.h"
#include "mt/talker/utterance.h"
#include "mt/talker/voices.h"

namespace mt::talker {

inline constexpr int kEspeakSampleRate = 22050;

struct SpeechConfig {
  // The espeak-ng-data folder, or the folder that contains it; "" for espeak-ng's own search
  // ($ESPEAK_DATA_PATH, then the compiled-in path, on Debian
  // /usr/lib/x86_64-linux-gnu/espeak-ng-data).
  std::string data_path;
};

// The process-wide espeak-ng engine.
class Synthesizer final : public SpeechEngine {
 public:
  Engine engine() const override { return Engine::kEspeak; }
  // espeak-ng's voice variants (the files of data_path()/voices/!v), sorted.
  std::vector<std::string> speakers() const override;

  // Initialises espeak-ng on the first successful call. Errors: kNotFound naming the path when
  // `config.data_path` holds no espeak-ng data (phontab) or espeak-ng cannot initialise from it;
  // kBusy when espeak-ng is already initialised from another path (it cannot be re-initialised
  // in one process). Thread-safe.
  static Expected<Synthesizer*> instance(const SpeechConfig& config = {});

  // Synthesises `text` (plain UTF-8, no SSML) with `voice`. Thread-safe, runs in parallel:
  // each call is a worker process forked from a single-threaded helper process that the first
  // instance() call forks (so call instance() before starting threads where you can; the
  // helper ends when this process does). Errors: kInvalidArgument (empty text, text over
  // 60 KiB, voice out of range: validate_voice()), kNotFound naming the voice (espeak-ng has
  // no such language, or no such variant file), kInternal (the worker or the helper process
  // failed), kIo (pipe/socket).
  // voice.engine must be kEspeak (kInvalidArgument otherwise); voice.shift is not applied
  // here (talker::synthesize() does that).
  Expected<Utterance> synthesize(const std::string& text, const Voice& voice) const override;

  // The espeak-ng-data folder in use.
  const std::string& data_path() const { return data_path_; }

 private:
  Synthesizer() = default;
  std::string data_path_;
  int helper_fd_ = -1;  // our end of the socket to the helper process
};

}  // namespace mt::talker
