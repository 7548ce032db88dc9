// The synthetic talker as a microphone signal: `sim:talker:SEED` (talker_source.h) is a person
// with a held-out voice saying held-out sentences, for the daemon's integration tests and for
// `meshtalk-lab feed` without a microphone (the lab's: meshtalkd and meshtalk do not link it).
//
// What SEED selects, deterministically: the voice (talker::voices_for_split(kTest)[SEED % 8],
// the test split's unseen speakers: espeak-ng variants for 0-4, flite's rms and slt and
// festival's slt for 5-7) and the sentences (talker::SentenceGenerator with the test
// split, so none of them was trained on). The clip is lead_in_s of silence, then the sentences,
// each followed by pause_s of silence; 16 kHz mono, as the dataset's audio.wav.
//
// Cost: one engine worker per sentence (talker/speech_engine.h), 20-200x real time by voice.
// Threads: any thread (the engines are process-wide and thread-safe); the first call for a
// flite voice forks flite's helper process, so make the source before starting threads.
#pragma once

#include <cstdint>
#include <vector>

#include "mt/core/error.h"
#include "mt/sim/wav_file.h"
#include "mt/talker/speech.h"

namespace mt::hostcommon {

struct TalkerAudioOptions {
  int sentences = 4;       // 1 .. 100
  double lead_in_s = 0.5;  // silence before the first sentence, 0 .. 10 s
  double pause_s = 0.6;    // silence after each sentence, 0 .. 10 s
};

struct TalkerAudio {
  sim::AudioClip audio;                       // 16 kHz mono, the whole clip
  std::vector<talker::Utterance> utterances;  // what was said, with its phoneme timings
  std::vector<std::size_t> starts;            // first sample of each utterance in `audio`
  talker::Voice voice;
};

// Errors: kInvalidArgument for options out of range; the talker's errors otherwise (kNotFound
// when espeak-ng's data or the word list is missing), naming what failed.
Expected<TalkerAudio> make_talker_audio(uint64_t seed, const TalkerAudioOptions& options = {});

}  // namespace mt::hostcommon
