// The speech engines of the synthetic talker behind one interface: espeak-ng (formant
// synthesis, speech.h), flite (flite_engine.h) and festival (festival_engine.h), the last two
// built from recordings of real speakers. A Voice names its engine (voices.h); synthesize()
// below picks the engine and applies the voice's frequency shift, so callers never branch on
// the engine.
//
// What every engine gives (the conformance suite tests/talker/speech_engine_test.cpp checks it
// for each one):
//   * 16 kHz mono audio (kSpeechSampleRate), samples in [-1, 1];
//   * phonemes in the talker's inventory (phonemes.h: espeak-ng mnemonics; engines with the
//     CMU/radio phone set map theirs with cmu_phone_symbol()), tiling [0, duration] without
//     gaps, pauses as "_", merged; a voiceless stop starts where its closure silence starts;
//   * the same text and voice give the same samples byte for byte, whatever was synthesised
//     before, from any thread;
//   * synthesize() may be called from several threads at once (each engine's header says how
//     it achieves that).
#pragma once

#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/talker/utterance.h"
#include "mt/talker/voices.h"

namespace mt::talker {

class SpeechEngine {
 public:
  virtual ~SpeechEngine() = default;

  virtual Engine engine() const = 0;

  // The speakers this engine has installed, as Voice::variant names them (espeak-ng: its
  // variant files; flite: "awb" "kal" "kal16" "rms" "slt"; festival: its voice names).
  virtual std::vector<std::string> speakers() const = 0;

  // Synthesises `text` with `voice` (voice.engine == engine(); voice.shift is NOT applied here,
  // see the free synthesize()). Errors: kInvalidArgument (empty text, voice out of range, voice
  // of another engine), kNotFound naming the speaker when it is not installed, kInternal /
  // kIo when the engine's process or library failed. Thread-safe.
  virtual Expected<Utterance> synthesize(const std::string& text, const Voice& voice) const = 0;
};

// The process-wide engine, initialised on first use (thread-safe). kNotFound naming the
// package to install when the engine or its data is absent.
Expected<const SpeechEngine*> speech_engine(Engine engine);

// Synthesises with voice.engine's engine and applies voice.shift: the engine speaks `shift`
// times slower (rate_wpm / shift) and the result is played `shift` times faster (resampled
// from 16000 * shift Hz to 16 kHz, hal::Resampler), so durations keep the voice's rate while
// every frequency, pitch and formants alike, is multiplied by `shift`: the sound of a smaller
// (> 1) or larger (< 1) speaker. Phoneme times are divided by `shift`, exactly as the audio.
Expected<Utterance> synthesize(const std::string& text, const Voice& voice);

}  // namespace mt::talker
