// English sentences for the synthetic talker: simple grammar templates filled from a word list
// (default /usr/share/dict/american-english, Debian's wamerican) and a built-in list of function
// words and common words.
//
// Split rule: a sentence belongs to the split that a hash of its exact text selects
// (sentence_split(): FNV-1a 64 of the UTF-8 text; 80 % train, 10 % val, 10 % test), and a
// generator emits only sentences of its own split. So train, val and test sentences are
// disjoint by construction, for any seeds, while they share the vocabulary (words are not
// split: every English phoneme must reach every split).
//
// Determinism: next() depends only on the seed, the split, the options and the word list's
// contents; the generator uses its own PRNG (SplitMix64), not <random>'s distributions, whose
// results differ between standard libraries.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/talker/split.h"

namespace mt::talker {

inline constexpr const char* kDefaultWordList = "/usr/share/dict/american-english";

struct SentenceOptions {
  std::string word_list_path = kDefaultWordList;
  int min_word_length = 3;  // letters, for words taken from the word list
  int max_word_length = 10;
  int min_words = 4;  // words per sentence (punctuation not counted)
  int max_words = 14;
};

// The filtered word list: lowercase ASCII alphabetic words of the allowed length, sorted into
// rough classes by their endings (the list carries no parts of speech).
class WordList {
 public:
  // Errors: kNotFound naming the path (no such file), kBadFormat naming it (fewer than 1000
  // usable words), kInvalidArgument for bad lengths.
  static Expected<std::shared_ptr<const WordList>> load(const SentenceOptions& options = {});

  std::size_t size() const { return total_; }
  const std::vector<std::string>& nouns() const { return nouns_; }
  const std::vector<std::string>& plurals() const { return plurals_; }
  const std::vector<std::string>& adjectives() const { return adjectives_; }
  const std::vector<std::string>& adverbs() const { return adverbs_; }
  const std::vector<std::string>& gerunds() const { return gerunds_; }
  const std::vector<std::string>& past() const { return past_; }

 private:
  WordList() = default;
  std::size_t total_ = 0;
  std::vector<std::string> nouns_, plurals_, adjectives_, adverbs_, gerunds_, past_;
};

// The split a sentence's text belongs to (see the split rule above).
Split sentence_split(const std::string& text);

// Produces sentences of 4-14 words ("The wooden kettle outlasted a restless harbor.") of one
// split. Not thread-safe; cheap to copy. Share one WordList among many generators.
class SentenceGenerator {
 public:
  // Loads the word list from options.word_list_path; errors as WordList::load.
  static Expected<SentenceGenerator> create(uint64_t seed, Split split,
                                            const SentenceOptions& options = {});
  SentenceGenerator(uint64_t seed, Split split, std::shared_ptr<const WordList> words,
                    const SentenceOptions& options = {});

  // The next sentence: capitalised, ending in '.' or '?', sometimes with a comma.
  std::string next();
  Split split() const { return split_; }

 private:
  uint64_t rand();                     // SplitMix64
  std::size_t uniform(std::size_t n);  // 0..n-1
  bool chance(int percent);
  std::string fill_template();

  uint64_t state_;
  Split split_;
  std::shared_ptr<const WordList> words_;
  SentenceOptions options_;
};

}  // namespace mt::talker
