// What a speech engine gives (speech_engine.h): the audio of one utterance and its phoneme
// timings in the talker's inventory.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "mt/sim/wav_file.h"
#include "mt/talker/voices.h"

namespace mt::talker {

inline constexpr int kSpeechSampleRate = 16000;

struct Phoneme {
  std::string symbol;       // inventory symbol (phonemes.h); "_" for every pause
  double start_s = 0.0;     // start in the utterance's audio, seconds
  double end_s = 0.0;       // end (the next phoneme's start), seconds
  double event_s = 0.0;     // the engine's reported position; > start_s for a moved stop
  int stress = 0;           // vowels: 0 unstressed, 1 secondary, 2 primary; consonants 0
  bool word_start = false;  // first phoneme of a word
};

struct Utterance {
  sim::AudioClip audio;  // 16 kHz mono
  std::vector<Phoneme> phonemes;
  std::string text;
  Voice voice;
  std::string phoneme_string;     // the engine's phonemes as text (espeak-ng:
                                  // espeak_TextToPhonemes() output, with stress marks)
  std::size_t espeak_frames = 0;  // espeak-ng only: the length of its 22050 Hz output; audio
                                  // has round(espeak_frames * 16000 / 22050) frames; 0 else
  double duration_s() const {
    return audio.sample_rate > 0 ? static_cast<double>(audio.frames()) / audio.sample_rate : 0.0;
  }
  // meta.json form of the timings: [{"p":"h","s":0.052,"e":0.101,"st":0,"w":true},...].
  std::string phonemes_json() const;
};

}  // namespace mt::talker
