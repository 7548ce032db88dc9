#include "mt/talker/sentences.h"

#include <algorithm>
#include <cerrno>
#include <fstream>
#include <string_view>

#include "mt/core/posix.h"

namespace mt::talker {
namespace {

bool ends_with(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

// Function words, and common words that carry English phonemes that are rare in a
// dictionary's long tail (/ʒ/ "measure", /ɔɪ/ "boy", /ð/ "father", /ʊ/ "book", /aɪə/ "fire",
// /ʊə/ "tour", ...), so that a few hundred sentences cover the whole inventory.
constexpr const char* kDetSingular[] = {"the",  "a",   "this",  "that", "every", "one",  "my",
                                        "your", "our", "their", "his",  "her",   "each", "another"};
constexpr const char* kDetPlural[] = {"the",   "these", "those", "some",  "many",    "our",
                                      "their", "your",  "two",   "three", "several", "few"};
constexpr const char* kPronouns[] = {"he", "she",    "they",    "we",       "you",
                                     "I",  "nobody", "someone", "everybody"};
constexpr const char* kPrepositions[] = {
    "in",     "on",     "near",    "under",  "over",   "with",    "without", "behind",
    "beside", "across", "through", "about",  "for",    "from",    "into",    "toward",
    "above",  "below",  "after",   "before", "around", "between", "beyond",  "against"};
constexpr const char* kConjunctions[] = {"and", "but",    "because", "while",    "although",
                                         "so",  "though", "until",   "whenever", "unless"};
constexpr const char* kCommonNouns[] = {
    "boy",      "toy",     "voice",    "choice",   "coin",       "noise",  "oil",     "joy",
    "treasure", "measure", "pleasure", "vision",   "television", "garage", "tour",    "cure",
    "jury",     "fire",    "tire",     "hour",     "flower",     "tower",  "power",   "year",
    "ear",      "beard",   "chair",    "hair",     "pair",       "square", "door",    "floor",
    "horse",    "north",   "car",      "star",     "heart",      "bird",   "nurse",   "word",
    "thing",    "thought", "mouth",    "truth",    "path",       "father", "mother",  "weather",
    "brother",  "feather", "thumb",    "judge",    "bridge",     "cheese", "church",  "sugar",
    "ship",     "shoe",    "wolf",     "foot",     "book",       "wood",   "cook",    "house",
    "cloud",    "town",    "cow",      "boat",     "road",       "phone",  "goat",    "cat",
    "hat",      "apple",   "cup",      "bus",      "sun",        "clock",  "box",     "dog",
    "law",      "ball",    "moon",     "king",     "song",       "ring",   "water",   "butter",
    "letter",   "bottle",  "button",   "mountain", "window",     "garden", "village", "yard",
    "youth",    "zoo",     "azure",    "leisure",  "closure",    "poison", "oyster",  "engine",
    "jacket",   "queen",   "whale",    "wheel",    "child",      "cellar", "pool",    "sheep",
    "tooth"};
constexpr const char* kCommonAdjectives[] = {
    "usual", "casual", "visual", "pure",  "poor",  "sure",   "rare",    "fair",    "near",
    "clear", "dear",   "brown",  "loud",  "round", "joyful", "royal",   "noisy",   "thin",
    "thick", "smooth", "young",  "huge",  "cheap", "fresh",  "strange", "orange",  "yellow",
    "warm",  "cold",   "tall",   "small", "good",  "wooden", "beige",   "curious", "quiet",
    "heavy", "other",  "wet",    "hot",   "full"};
constexpr const char* kCommonPast[] = {
    "pushed", "looked", "enjoyed", "measured", "wished",  "judged", "thought", "bought",
    "found",  "took",   "saw",     "heard",    "shared",  "joined", "chose",   "moved",
    "pulled", "washed", "watched", "pleased",  "annoyed", "toured"};
constexpr const char* kCommonGerunds[] = {
    "looking",  "pushing", "cooking", "choosing", "measuring", "enjoying", "singing",
    "thinking", "waiting", "sharing", "watching", "breathing", "pouring",  "shouting"};
constexpr const char* kCommonAdverbs[] = {"usually",  "surely", "quietly",  "loudly",  "truly",
                                          "nearly",   "rarely", "often",    "always",  "never",
                                          "together", "slowly", "visually", "casually"};

template <std::size_t N>
std::vector<std::string> to_vector(const char* const (&words)[N]) {
  return std::vector<std::string>(std::begin(words), std::end(words));
}

// FNV-1a, 64 bits (Fowler, Noll, Vo; http://www.isthe.com/chongo/tech/comp/fnv/).
uint64_t fnv1a(std::string_view s) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : s) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  return h;
}

int count_words(const std::string& s) {
  int n = 0;
  bool in_word = false;
  for (char c : s) {
    const bool letter = c != ' ' && c != ',' && c != '.' && c != '?';
    if (letter && !in_word) ++n;
    in_word = letter;
  }
  return n;
}

}  // namespace

Expected<std::shared_ptr<const WordList>> WordList::load(const SentenceOptions& options) {
  const std::string& path = options.word_list_path;
  if (options.min_word_length < 1 || options.max_word_length < options.min_word_length) {
    return Error(Errc::kInvalidArgument, "word lengths " + std::to_string(options.min_word_length) +
                                             ".." + std::to_string(options.max_word_length));
  }
  MT_RETURN_IF_ERROR(check_regular_file(path, "word list"));
  std::ifstream in(path);
  if (!in) return Error(Errc::kIo, "cannot open word list " + path);
  std::shared_ptr<WordList> list(new WordList());
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const auto len = static_cast<int>(line.size());
    if (len < options.min_word_length || len > options.max_word_length) continue;
    bool ok = true;
    for (char c : line) ok = ok && c >= 'a' && c <= 'z';
    if (!ok) continue;
    ++list->total_;
    const std::string_view w(line);
    if (len >= 5 && ends_with(w, "ly")) {
      list->adverbs_.push_back(line);
    } else if (len >= 6 && ends_with(w, "ing")) {
      list->gerunds_.push_back(line);
    } else if (len >= 5 && ends_with(w, "ed")) {
      list->past_.push_back(line);
    } else if (len >= 4 && ends_with(w, "s") && !ends_with(w, "ss") && !ends_with(w, "us") &&
               !ends_with(w, "is")) {
      list->plurals_.push_back(line);
    } else if (ends_with(w, "ous") || ends_with(w, "ful") || ends_with(w, "ive") ||
               ends_with(w, "able") || ends_with(w, "ible") || ends_with(w, "al") ||
               ends_with(w, "ic") || ends_with(w, "ish") || ends_with(w, "less") ||
               ends_with(w, "ent") || ends_with(w, "ant") || ends_with(w, "ary")) {
      list->adjectives_.push_back(line);
    } else {
      list->nouns_.push_back(line);
    }
  }
  if (in.bad()) return Error(Errc::kIo, "reading word list " + path + " failed");
  if (list->total_ < 1000 || list->nouns_.empty() || list->plurals_.empty() ||
      list->adjectives_.empty() || list->adverbs_.empty() || list->gerunds_.empty() ||
      list->past_.empty()) {
    return Error(Errc::kBadFormat,
                 "word list " + path + " has only " + std::to_string(list->total_) +
                     " usable words (lowercase a-z, " + std::to_string(options.min_word_length) +
                     "-" + std::to_string(options.max_word_length) +
                     " letters; at least 1000 needed)");
  }
  return std::shared_ptr<const WordList>(std::move(list));
}

Split sentence_split(const std::string& text) {
  // The top bits of the hash (FNV-1a's low bits mix poorly for short suffix changes).
  const uint64_t bucket = (fnv1a(text) >> 32) % 10;
  if (bucket < 8) return Split::kTrain;
  return bucket == 8 ? Split::kVal : Split::kTest;
}

Expected<SentenceGenerator> SentenceGenerator::create(uint64_t seed, Split split,
                                                      const SentenceOptions& options) {
  auto words = WordList::load(options);
  if (!words.ok()) return words.error();
  return SentenceGenerator(seed, split, std::move(words).value(), options);
}

SentenceGenerator::SentenceGenerator(uint64_t seed, Split split,
                                     std::shared_ptr<const WordList> words,
                                     const SentenceOptions& options)
    : state_(seed ^ (0x9e3779b97f4a7c15ull * (static_cast<uint64_t>(split) + 1))),
      split_(split),
      words_(std::move(words)),
      options_(options) {
  // The templates give 4 to 13 words; keep the range reachable so that next() ends.
  options_.min_words = std::clamp(options.min_words, 1, 13);
  options_.max_words = std::max(options_.min_words, options.max_words);
}

// SplitMix64 (Steele, Lea, Flood, "Fast splittable pseudorandom number generators", OOPSLA 2014).
uint64_t SentenceGenerator::rand() {
  uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

std::size_t SentenceGenerator::uniform(std::size_t n) {
  // Multiply-shift (Lemire); the tiny bias for n << 2^64 does not matter here.
  return static_cast<std::size_t>((static_cast<unsigned __int128>(rand()) * n) >> 64);
}

bool SentenceGenerator::chance(int percent) {
  return uniform(100) < static_cast<std::size_t>(percent);
}

std::string SentenceGenerator::fill_template() {
  static const auto det = to_vector(kDetSingular);
  static const auto det_pl = to_vector(kDetPlural);
  static const auto pron = to_vector(kPronouns);
  static const auto prep = to_vector(kPrepositions);
  static const auto conj = to_vector(kConjunctions);
  static const auto c_noun = to_vector(kCommonNouns);
  static const auto c_adj = to_vector(kCommonAdjectives);
  static const auto c_past = to_vector(kCommonPast);
  static const auto c_ger = to_vector(kCommonGerunds);
  static const auto c_adv = to_vector(kCommonAdverbs);
  auto pick = [&](const std::vector<std::string>& v) -> const std::string& {
    return v[uniform(v.size())];
  };
  // A content word: one in four from the common words, the rest from the word list.
  auto content = [&](const std::vector<std::string>& common,
                     const std::vector<std::string>& listed) {
    return chance(25) ? pick(common) : pick(listed);
  };
  auto plural_of = [&](const std::string& noun) {
    if (ends_with(noun, "s") || ends_with(noun, "sh") || ends_with(noun, "ch") ||
        ends_with(noun, "x")) {
      return noun + "es";
    }
    return noun + "s";
  };

  // Templates; slots: D determiner, Dp plural determiner, N noun, Ns plural noun, A adjective,
  // a optional adjective (half the time), V past verb, G gerund, R adverb, P preposition,
  // Pn pronoun, C conjunction; other tokens are literal. The last token is the punctuation.
  static const std::vector<std::vector<std::string_view>> kTemplates = {
      {"D", "a", "N", "V", "D", "a", "N", "."},
      {"Pn", "V", "D", "N", "P", "Dp", "a", "Ns", "."},
      {"D", "a", "N", "was", "G", "P", "D", "a", "N", "."},
      {"Pn", "R", "V", "D", "a", "N", "."},
      {"did", "D", "a", "N", "see", "Dp", "Ns", "?"},
      {"Dp", "Ns", "were", "A", "P", "D", "N", "."},
      {"Pn", "said", "that", "D", "N", "V", "Dp", "Ns", "."},
      {"there", "is", "D", "a", "N", "P", "D", "N", ",", "C", "D", "N", "V", "."},
      {"D", "a", "N", "and", "D", "a", "N", "V", "P", "Dp", "Ns", "."},
      {"Pn", "will", "never", "forget", "D", "a", "N", "."},
      {"is", "D", "N", "A", "?"},
      {"Pn", "V", "D", "N", ",", "C", "D", "N", "was", "G", "R", "."},
      {"where", "are", "Dp", "a", "Ns", "?"},
      {"D", "N", "P", "D", "N", "V", "R", ",", "C", "Pn", "V", "Dp", "Ns", "."},
      {"why", "is", "D", "a", "N", "G", "P", "D", "N", "?"},
      {"R", ",", "D", "a", "N", "V", "D", "N", "."},
  };
  const auto& tpl = kTemplates[uniform(kTemplates.size())];
  std::vector<std::string> out;
  std::size_t article_at = std::string::npos;  // index of an "a" determiner awaiting "a"/"an"
  for (const std::string_view slot : tpl) {
    std::string w;
    if (slot == "D") {
      w = pick(det);
    } else if (slot == "Dp") {
      w = pick(det_pl);
    } else if (slot == "N") {
      w = content(c_noun, words_->nouns());
    } else if (slot == "Ns") {
      w = chance(25) ? plural_of(pick(c_noun)) : pick(words_->plurals());
    } else if (slot == "A") {
      w = content(c_adj, words_->adjectives());
    } else if (slot == "a") {
      if (!chance(50)) continue;
      w = content(c_adj, words_->adjectives());
    } else if (slot == "V") {
      w = content(c_past, words_->past());
    } else if (slot == "G") {
      w = content(c_ger, words_->gerunds());
    } else if (slot == "R") {
      w = content(c_adv, words_->adverbs());
    } else if (slot == "P") {
      w = pick(prep);
    } else if (slot == "Pn") {
      w = pick(pron);
    } else if (slot == "C") {
      w = pick(conj);
    } else {
      w = std::string(slot);
    }
    if (article_at != std::string::npos && w != "," && w != "." && w != "?") {
      const char c = w[0];
      if (c == 'a' || c == 'e' || c == 'i' || c == 'o' || c == 'u') out[article_at] = "an";
      article_at = std::string::npos;
    }
    if ((slot == "D") && w == "a") article_at = out.size();
    out.push_back(std::move(w));
  }
  std::string s;
  for (const std::string& w : out) {
    if (!s.empty() && w != "," && w != "." && w != "?") s += ' ';
    s += w;
  }
  if (!s.empty() && s[0] >= 'a' && s[0] <= 'z') s[0] = static_cast<char>(s[0] - 'a' + 'A');
  return s;
}

std::string SentenceGenerator::next() {
  for (;;) {
    std::string s = fill_template();
    const int n = count_words(s);
    if (n < options_.min_words || n > options_.max_words) continue;
    if (sentence_split(s) == split_) return s;
  }
}

}  // namespace mt::talker
