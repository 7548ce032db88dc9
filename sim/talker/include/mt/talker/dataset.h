// The dataset generator: a population of synthetic people saying sentences, written in the
// on-disk format of docs/dataset-format.md (DESIGN.md, "Dataset on disk").
//
// Splits are disjoint in identities (global ids: train first, then val, then test), in
// sentences (talker/sentences.h hashes each sentence into one split) and in voices (the test
// split's voices use settings no training voice has, talker/voices.h; each training person
// has a voice of their own unless DatasetOptions::personal_voices is off).
//
// Determinism: every sequence depends only on the options' seed and its own indices, so the
// same options give the same bytes, whatever the number of worker threads.
//
// Resumable and safe: each sequence is written into "<name>.tmp" and renamed when complete;
// dataset.json is written first with "complete": false and rewritten at the end. Running the
// generator again on the same folder with the same options finishes an interrupted run; with
// different options it refuses and names the option that differs.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/facekit/face_model.h"
#include "mt/talker/voices.h"

namespace mt::talker {

struct DatasetOptions {
  std::string out_dir;
  uint32_t train_identities = 150;
  uint32_t val_identities = 20;
  uint32_t test_identities = 40;
  uint32_t sentences_per_identity = 10;
  uint64_t seed = 1;
  std::string facekit_dir;  // "" finds it (facekit::find_facekit_dir)
  facekit::Topology topology = facekit::Topology::kNarrow;
  unsigned jobs = 0;  // worker threads; 0: one per core
  // Each training person speaks in a voice of their own (talker::personal_voice: a bank
  // voice's accent with another espeak-ng variant, pitch, range and rate); false: every person
  // takes a bank voice as it is (16 training voices; the data of the first shipped model).
  // VAL and TEST people always take bank voices.
  bool personal_voices = true;
  // The speech engines whose voices people take (speech_engine.h); the bank's voices of other
  // engines are left out of every split. Every engine named must be installed.
  std::vector<Engine> engines = {Engine::kEspeak, Engine::kFlite, Engine::kFestival};
};

struct DatasetProgress {
  uint64_t done = 0;       // sequences finished (skipped ones of a resumed run included)
  uint64_t total = 0;
  double audio_s = 0;      // seconds of audio written so far by this run
};

struct DatasetSummary {
  uint64_t sequences = 0;
  uint64_t resumed = 0;           // sequences found complete and kept
  double audio_s[3] = {0, 0, 0};  // per split: train, val, test (whole dataset)
  uint64_t voices[3] = {0, 0, 0};  // distinct voice settings per split
  uint64_t frames = 0;
  double wall_s = 0;
};

// One sequence read back: what a viewer or checker needs to compose its meshes.
struct SequenceData {
  std::string dir;
  std::string audio_path;          // dir/audio.wav
  std::string text;
  std::string voice;               // meta.json's voice name ("" when it names none)
  std::string engine;              // its engine ("espeak-ng" when meta.json names none: the
                                   // datasets made before there were other engines)
  facekit::Topology topology = facekit::Topology::kNarrow;  // from the dataset's dataset.json
  uint32_t frames = 0;
  uint32_t channels = 0;           // blendshapes per frame (53)
  std::vector<float> weights;      // frames × channels
  std::vector<float> identity;     // identity coefficients
};

// Reads DATASET/SPLIT/seq_NNNNNN. Errors name the file: kNotFound (missing), kCorrupt
// (weights.f32 size not frames × channels × 4, bad JSON, format_version other than 1).
Expected<SequenceData> read_sequence(const std::string& seq_dir);

// Generates the dataset. `progress` (optional) is called from one thread at a time, after
// each sequence. Errors name the folder, file or sequence that failed.
Expected<DatasetSummary> generate_dataset(const DatasetOptions& options,
                                          const std::function<void(const DatasetProgress&)>& progress = {});

}  // namespace mt::talker
