// Forced phone alignment with pocketsphinx 0.8+5prealpha (contract: mt/align/align.h).
//
// Why a grammar whose arcs are phones. What 5prealpha offers, tried on goforward.raw and the
// cards recordings of pocketsphinx-testdata:
//   - pocketsphinx_continuous splits a file at pauses and aligns each piece on its own; with a
//     grammar of the whole sentence the pieces then fail to match. Not usable.
//   - pocketsphinx_batch (this version) has no phone-segmentation output (no -phsegdir), and
//     the library's state-alignment search (ps_alignment, state_align_search) is internal:
//     its headers are not installed.
//   - An FSG search over the transcript's WORDS aligns well, but ps_seg_iter() then gives
//     word segments only.
//   - The same FSG search over PHONES does what we need in one pass: every phone of the
//     transcript becomes a one-phone "word" of its own (added to the dictionary under a name
//     that encodes word index, pronunciation alternative and position, so that a segment says
//     where it belongs), the grammar strings them in order, and ps_seg_iter() gives one
//     segment per phone. The search models the context of one-phone words across their
//     boundaries (triphones), so nothing is lost against the word grammar: on goforward.raw
//     the word boundaries of both agree within a frame.
// Alternative pronunciations are parallel phone chains between the same two states; silence
// is a self-loop at every word boundary (so optional and repeatable); filler insertion
// everywhere (-fsgusefiller) is off, so no silence can fall inside a word. Voice activity
// detection is off (-remove_silence no) and the cepstral mean is the whole file's (-cmn
// batch, one ps_process_raw call with full_utt), so the file is one utterance. Beams are
// wide: the grammar is a single path, so the search is cheap, and a narrow beam could prune
// the one path that reaches the final state. -bestpath is off: the lattice pass is for word
// graphs, the Viterbi back-trace is the alignment.
#include "mt/align/align.h"

#include <pocketsphinx.h>
#include <sphinxbase/err.h>
#include <sphinxbase/fsg_model.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <sstream>

namespace mt::align {
namespace {

struct DecoderFree {
  void operator()(ps_decoder_t* p) const { ps_free(p); }
};
struct ConfigFree {
  void operator()(cmd_ln_t* c) const { cmd_ln_free_r(c); }
};
struct FsgFree {
  void operator()(fsg_model_t* f) const { fsg_model_free(f); }
};
struct SegFree {
  void operator()(ps_seg_t* s) const { ps_seg_free(s); }
};
struct CFree {
  void operator()(char* s) const { std::free(s); }
};
using DecoderPtr = std::unique_ptr<ps_decoder_t, DecoderFree>;
using ConfigPtr = std::unique_ptr<cmd_ln_t, ConfigFree>;
using FsgPtr = std::unique_ptr<fsg_model_t, FsgFree>;
using CString = std::unique_ptr<char, CFree>;

constexpr const char* kSilence = "<sil>";
constexpr const char* kSearch = "mt_align";

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::vector<std::string> split_ws(const std::string& s) {
  std::istringstream in(s);
  std::vector<std::string> out;
  for (std::string w; in >> w;) out.push_back(w);
  return out;
}

// Where a phone "word" of the grammar belongs.
struct PhoneKey {
  int word = 0, alternative = 0, position = 0;
  std::string phone;  // lower case
};

std::string phone_word_name(const PhoneKey& k) {
  return "w" + std::to_string(k.word) + "a" + std::to_string(k.alternative) + "p" +
         std::to_string(k.position) + "_" + k.phone;
}

}  // namespace

std::vector<std::string> transcript_words(std::string_view transcript) {
  std::vector<std::string> out;
  std::string cur;
  const auto flush = [&] {
    // Drop punctuation around the word; keep apostrophes inside it.
    size_t b = 0, e = cur.size();
    while (b < e && !std::isalnum(static_cast<unsigned char>(cur[b]))) ++b;
    while (e > b && !std::isalnum(static_cast<unsigned char>(cur[e - 1]))) --e;
    if (e > b) out.push_back(lower(cur.substr(b, e - b)));
    cur.clear();
  };
  for (char c : transcript) {
    if (std::isspace(static_cast<unsigned char>(c)) || c == '-')
      flush();
    else
      cur += c;
  }
  flush();
  return out;
}

struct Aligner::Impl {
  AlignerOptions options;
  DecoderPtr ps;
  int frame_rate = 100;
  double frame_offset_s = 0;  // a frame boundary in time: k / frame_rate + this
  std::map<std::string, PhoneKey> phone_words;  // every phone word added so far
};

Aligner::Aligner(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Aligner::~Aligner() = default;

Expected<std::unique_ptr<Aligner>> Aligner::create(const AlignerOptions& options) {
  namespace fs = std::filesystem;
  if (!fs::is_regular_file(fs::path(options.acoustic_model) / "mdef"))
    return Error(Errc::kNotFound,
                      "pocketsphinx acoustic model " + options.acoustic_model +
                          ": missing (no mdef there; Debian package pocketsphinx-en-us)");
  if (!fs::is_regular_file(options.dictionary))
    return Error(Errc::kNotFound, "pocketsphinx dictionary " + options.dictionary +
                                           ": missing (Debian package pocketsphinx-en-us)");
  // Before anything logs: pocketsphinx writes its whole configuration and progress to stderr.
  err_set_logfp(options.verbose ? stderr : nullptr);
  std::vector<const char*> argv = {"-hmm", options.acoustic_model.c_str(),
                                   "-dict", options.dictionary.c_str(),
                                   "-remove_silence", "no",
                                   "-fsgusefiller", "no",
                                   "-cmn", "batch",
                                   "-bestpath", "no",
                                   "-beam", "1e-80",
                                   "-pbeam", "1e-80",
                                   "-wbeam", "1e-60"};
  if (!options.verbose) {
    argv.push_back("-logfn");
    argv.push_back("/dev/null");
  }
  ConfigPtr config(cmd_ln_parse_r(nullptr, ps_args(), static_cast<int32>(argv.size()),
                                  const_cast<char**>(argv.data()), TRUE));
  if (!config) return Error(Errc::kInternal, "pocketsphinx refused its configuration");
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->ps.reset(ps_init(config.get()));  // keeps its own reference to the configuration
  if (!impl->ps)
    return Error(Errc::kInternal, "pocketsphinx could not load " + options.acoustic_model +
                                           " with " + options.dictionary +
                                           " (run with --verbose to see its log)");
  impl->frame_rate = cmd_ln_int32_r(config.get(), "-frate");
  if (impl->frame_rate <= 0) impl->frame_rate = 100;
  // Frame k analyses the window [k / frate, k / frate + wlen): its centre lies half a window
  // in, and the boundary between two frames half-way between their centres.
  const double wlen = cmd_ln_float32_r(config.get(), "-wlen");
  impl->frame_offset_s = std::max(0.0, 0.5 * (wlen - 1.0 / impl->frame_rate));
  return std::unique_ptr<Aligner>(new Aligner(std::move(impl)));
}

Expected<std::vector<std::vector<std::string>>> Aligner::pronunciations(const std::string& word) {
  std::vector<std::vector<std::string>> out;
  // The CMU dictionary lists alternatives as "word(2)", "word(3)", ...
  for (int alt = 1;; ++alt) {
    const std::string key = alt == 1 ? word : word + "(" + std::to_string(alt) + ")";
    CString phones(ps_lookup_word(impl_->ps.get(), key.c_str()));
    if (!phones) break;
    std::vector<std::string> p = split_ws(lower(phones.get()));
    if (!p.empty()) out.push_back(std::move(p));
  }
  if (out.empty())
    return Error(Errc::kInvalidArgument, "word '" + word + "' is not in the dictionary " +
                                                  impl_->options.dictionary);
  return out;
}

Expected<Alignment> Aligner::align(std::span<const float> audio, std::string_view transcript) {
  ps_decoder_t* ps = impl_->ps.get();
  const std::vector<std::string> words = transcript_words(transcript);
  if (words.empty()) return Error(Errc::kInvalidArgument, "the transcript has no word");
  std::vector<std::vector<std::vector<std::string>>> prons;
  int32 states = 1;
  for (const std::string& w : words) {
    auto p = pronunciations(w);
    if (!p) return p.error();
    for (const auto& alt : *p) states += static_cast<int32>(alt.size());
    prons.push_back(std::move(*p));
  }

  // The grammar: state 0, then one state per word end; the phones of each alternative run
  // through states of their own from the previous word's end to this word's end.
  FsgPtr fsg(fsg_model_init("mt_align", ps_get_logmath(ps), 1.0f, states));
  if (!fsg) return Error(Errc::kInternal, "pocketsphinx: fsg_model_init failed");
  const int32 sil = fsg_model_word_add(fsg.get(), kSilence);
  int32 next = 1, boundary = 0;
  fsg_model_trans_add(fsg.get(), boundary, boundary, 0, sil);
  for (size_t w = 0; w < words.size(); ++w) {
    const int32 end = next++;
    for (size_t a = 0; a < prons[w].size(); ++a) {
      const auto& phones = prons[w][a];
      int32 from = boundary;
      for (size_t k = 0; k < phones.size(); ++k) {
        const PhoneKey key{static_cast<int>(w), static_cast<int>(a), static_cast<int>(k), phones[k]};
        const std::string name = phone_word_name(key);
        if (!impl_->phone_words.contains(name)) {
          std::string upper = phones[k];
          for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
          if (ps_add_word(ps, name.c_str(), upper.c_str(), FALSE) < 0)
            return Error(Errc::kInternal, "pocketsphinx refused the phone '" + phones[k] +
                                                   "' of '" + words[w] + "'");
          impl_->phone_words.emplace(name, key);
        }
        const int32 to = k + 1 == phones.size() ? end : next++;
        fsg_model_trans_add(fsg.get(), from, to, 0, fsg_model_word_add(fsg.get(), name.c_str()));
        from = to;
      }
    }
    boundary = end;
    fsg_model_trans_add(fsg.get(), boundary, boundary, 0, sil);
  }
  fsg->start_state = 0;
  fsg->final_state = boundary;
  if (ps_set_fsg(ps, kSearch, fsg.get()) < 0 || ps_set_search(ps, kSearch) < 0)
    return Error(Errc::kInternal, "pocketsphinx refused the grammar of '" +
                                           std::string(transcript) + "'");

  std::vector<int16> pcm(audio.size());
  for (size_t i = 0; i < audio.size(); ++i)
    pcm[i] = static_cast<int16>(std::lround(std::clamp(audio[i], -1.0f, 1.0f) * 32767.0f));
  const double audio_s = static_cast<double>(audio.size()) / 16000.0;
  char audio_len[32];
  std::snprintf(audio_len, sizeof audio_len, "%.2f s", audio_s);
  const std::string what = "alignment failed: " + std::to_string(words.size()) + " words in " +
                           audio_len + " of audio";
  if (ps_start_utt(ps) < 0) return Error(Errc::kInternal, "pocketsphinx: ps_start_utt failed");
  if (ps_process_raw(ps, pcm.data(), pcm.size(), FALSE, TRUE) < 0) {
    ps_end_utt(ps);
    return Error(Errc::kBadFormat, what + ": the decoder refused the audio");
  }
  ps_end_utt(ps);
  int32 score = 0;
  if (ps_get_hyp(ps, &score) == nullptr)
    return Error(Errc::kBadFormat,
                      what + ": no path through the grammar reaches its end (audio too short "
                             "for the transcript, or not this speech)");

  Alignment out;
  out.audio_s = audio_s;
  for (size_t w = 0; w < words.size(); ++w) out.words.push_back({words[w], "", -1, -1});
  const double frame_s = 1.0 / impl_->frame_rate;
  std::vector<int> chosen(words.size(), -1), next_pos(words.size(), 0);
  int last_word = 0;
  for (std::unique_ptr<ps_seg_t, SegFree> seg(ps_seg_iter(ps)); seg;) {
    int sf = 0, ef = 0;
    ps_seg_frames(seg.get(), &sf, &ef);
    const std::string name = ps_seg_word(seg.get());
    seg.reset(ps_seg_next(seg.release()));  // frees the iterator at the end
    AlignedPhone ph;
    ph.start_s = sf == 0 ? 0.0 : std::min(audio_s, sf * frame_s + impl_->frame_offset_s);
    ph.end_s = std::min(audio_s, (ef + 1) * frame_s + impl_->frame_offset_s);
    if (name == kSilence) {
      ph.phone = "sil";
    } else {
      const auto it = impl_->phone_words.find(name);
      if (it == impl_->phone_words.end())
        return Error(Errc::kInternal, what + ": the decoder returned '" + name +
                                               "', which is not in the grammar");
      const PhoneKey& k = it->second;
      const size_t w = static_cast<size_t>(k.word);
      // The grammar allows nothing else; check anyway (the path must walk the words in order).
      if (k.word < last_word || k.position != next_pos[w] ||
          (chosen[w] >= 0 && chosen[w] != k.alternative))
        return Error(Errc::kInternal, what + ": the decoder's path leaves the grammar at '" +
                                               name + "'");
      last_word = k.word;
      chosen[w] = k.alternative;
      ++next_pos[w];
      ph.phone = k.phone;
      ph.word = k.word;
      AlignedWord& aw = out.words[w];
      if (aw.start_s < 0) aw.start_s = ph.start_s;
      aw.end_s = ph.end_s;
    }
    if (!out.phones.empty() && ph.start_s < out.phones.back().end_s - 1e-9)
      return Error(Errc::kInternal, what + ": segments out of time order");
    if (ph.end_s > ph.start_s) out.phones.push_back(std::move(ph));
  }
  for (size_t w = 0; w < words.size(); ++w) {
    if (chosen[w] < 0 ||
        next_pos[w] != static_cast<int>(prons[w][static_cast<size_t>(chosen[w])].size()))
      return Error(Errc::kBadFormat, what + ": the word '" + words[w] +
                                              "' is not complete in the decoder's path");
    std::string p;
    for (const auto& s : prons[w][static_cast<size_t>(chosen[w])]) p += (p.empty() ? "" : " ") + s;
    out.words[w].pronunciation = std::move(p);
  }
  return out;
}

}  // namespace mt::align
