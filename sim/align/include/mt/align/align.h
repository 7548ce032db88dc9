// mt::align: forced phone alignment of speech against its transcript with pocketsphinx
// (Debian 12's 0.8+5prealpha and its US-English acoustic model and CMU dictionary). Lab side
// (issue 16 §3, `meshtalk-lab eval-real`): linked into the lab tool `meshtalk-lab` only, never
// into meshtalkd.
//
// Method (chosen by trying what 5prealpha offers; the reasons are in src/align.cpp):
//   one finite-state grammar per utterance whose arcs are PHONES: the transcript's words in
//   order, each word's pronunciations from the dictionary as parallel chains of phones (the
//   decoder picks the alternative that fits), an optional, repeatable silence at every word
//   boundary and at both ends. The whole recording is decoded as one utterance (no voice
//   activity detection, cepstral mean over the whole file), and the best path through the
//   grammar is the alignment: one segment per phone with its 10 ms frames.
//
// Inputs: 16 kHz mono samples in [-1, 1] (the acoustic model's rate; resample before) and a
// transcript in plain words. Words are lower-cased and split at white space and hyphens;
// punctuation around a word is dropped, apostrophes inside it kept ("don't").
//
// Errors (values, never exceptions):
//   kNotFound         the acoustic model folder or dictionary is missing (create)
//   kInvalidArgument  the transcript has no word, or a word is not in the dictionary (the
//                     message names the word: "word 'zyx' is not in the dictionary ...")
//   kBadFormat        the audio is shorter than the grammar can be spoken in, or no path
//                     through the grammar reaches its end ("alignment failed: ...")
//   kInternal         pocketsphinx refused its configuration or the grammar
//
// Threading: an Aligner owns one pocketsphinx decoder; use it from one thread at a time.
// Separate Aligners may run on separate threads, but create() sets pocketsphinx's
// process-wide log destination, so create them from one thread.
//
// Limits: the alignment is forced. A transcript that does not match the speech still gets a
// path (with odd durations); the aligner cannot tell. Times are quantised to 10 ms frames
// (placed half-way between the centres of the analysis windows on either side). Every phone
// lasts at least 3 frames (the acoustic model's HMMs have 3 states): speech the model hears
// badly (a whisper, a synthetic voice) can be pushed into a pause and squeezed.
#pragma once

#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mt/core/error.h"

namespace mt::align {

struct AlignerOptions {
  std::string acoustic_model = "/usr/share/pocketsphinx/model/en-us/en-us";
  std::string dictionary = "/usr/share/pocketsphinx/model/en-us/cmudict-en-us.dict";
  bool verbose = false;  // false: pocketsphinx's own log is discarded; true: it goes to stderr
};

// One aligned phone (or silence) in the recording's time: [start_s, end_s).
struct AlignedPhone {
  std::string phone;  // the dictionary's phone, lower case without stress ("p", "aa"); "sil"
  int word = -1;      // index into Alignment::words; -1 for silence
  double start_s = 0, end_s = 0;
};

struct AlignedWord {
  std::string word;           // as looked up (lower case)
  std::string pronunciation;  // the alternative the decoder chose, phones separated by spaces
  double start_s = 0, end_s = 0;
};

struct Alignment {
  std::vector<AlignedWord> words;    // every transcript word, in order
  std::vector<AlignedPhone> phones;  // in time order, contiguous, silences included
  double audio_s = 0;
};

// The words of a transcript as the aligner looks them up (see "Inputs").
std::vector<std::string> transcript_words(std::string_view transcript);

class Aligner {
 public:
  static Expected<std::unique_ptr<Aligner>> create(const AlignerOptions& options = {});
  ~Aligner();
  Aligner(const Aligner&) = delete;
  Aligner& operator=(const Aligner&) = delete;

  // The dictionary's pronunciations of `word` (lower case), each a list of phones in lower
  // case; kInvalidArgument naming the word when it has none.
  Expected<std::vector<std::vector<std::string>>> pronunciations(const std::string& word);

  // Aligns `audio` (16 kHz mono) with `transcript`. Errors: see the top of this file.
  Expected<Alignment> align(std::span<const float> audio, std::string_view transcript);

  struct Impl;

 private:
  explicit Aligner(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mt::align
