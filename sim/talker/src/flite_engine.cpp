#include "mt/talker/flite_engine.h"

#include <fcntl.h>
#include <unistd.h>

extern "C" {
#include <flite/cst_cg.h>
#include <flite/cst_error.h>
#include <flite/flite.h>
#include <flite/flite_version.h>

cst_voice* register_cmu_us_awb(const char* voxdir);
cst_voice* register_cmu_us_kal(const char* voxdir);
cst_voice* register_cmu_us_kal16(const char* voxdir);
cst_voice* register_cmu_us_rms(const char* voxdir);
cst_voice* register_cmu_us_slt(const char* voxdir);
}

#include <algorithm>
#include <cmath>
#include <csetjmp>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <mutex>
#include <type_traits>
#include <vector>

#include "fork_server.h"
#include "mt/core/log.h"
#include "mt/talker/phonemes.h"
#include "stop_closure.h"

namespace mt::talker {
namespace {

// ---- The speakers. ----

constexpr FliteSpeaker kSpeakers[] = {
    {"awb", "en-gb-scotland", Gender::kMale, 16000, true},
    {"kal", "en-us", Gender::kMale, 8000, true},
    {"kal16", "en-us", Gender::kMale, 16000, true},
    {"rms", "en-us", Gender::kMale, 16000, false},
    {"slt", "en-us", Gender::kFemale, 16000, true},
};
constexpr int kSpeakerCount = static_cast<int>(std::size(kSpeakers));

int speaker_index(const std::string& name) {
  for (int i = 0; i < kSpeakerCount; ++i) {
    if (name == kSpeakers[i].name) return i;
  }
  return -1;
}

// ---- The wire format between the caller and a worker (fork_server.h). ----

constexpr uint32_t kRequestMagic = 0x4d54464cu;  // "MTFL", version 1
constexpr uint32_t kReplyMagic = 0x4d544652u;    // "MTFR", version 1

struct WireRequest {
  uint32_t magic;
  int32_t speaker;  // index into kSpeakers
  int32_t pitch, range, rate_wpm;
  uint32_t text_chars;  // the text follows
};

enum WorkerStatus : int32_t { kWorkerOk = 0, kWorkerBadRequest = 1, kWorkerFliteError = 2 };

struct WireReplyHeader {
  uint32_t magic;
  int32_t status;
  int32_t sample_rate;
  int32_t pad;
  uint64_t samples;  // int16 samples follow, then the segments
  uint64_t segments;
};

struct WireSegment {
  char name[16];  // NUL-terminated CMU phone (longer names are cut: they are not in the table)
  double end_s;
  int32_t stress;      // the syllable's stress, -1 when the segment has no syllable (pauses)
  int32_t word_start;  // 1: the first segment of a word
};
static_assert(std::is_trivially_copyable_v<WireSegment> && sizeof(WireSegment) == 32);
static_assert(sizeof(WireReplyHeader) == 32 && sizeof(WireRequest) == 24);

template <typename T>
void append(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}

// ---- The helper and worker side: flite calls only. ----

cst_voice* g_voices[kSpeakerCount] = {};  // registered in the helper; workers inherit them

void register_voices() {
  // flite prints warnings on stderr from inside a synthesis (the kal voices lack a few
  // diphones: "udb failed to find entry for: w-r"), which would land in the middle of a
  // caller's progress bar; its errors reach us through cst_errjmp instead, and a worker that
  // dies is reported by the parent. So the helper and its workers write nowhere.
  if (const int null_fd = ::open("/dev/null", O_WRONLY); null_fd >= 0) {
    ::dup2(null_fd, 2);
    if (null_fd != 2) ::close(null_fd);
  }
  flite_init();
  g_voices[0] = register_cmu_us_awb(nullptr);
  g_voices[1] = register_cmu_us_kal(nullptr);
  g_voices[2] = register_cmu_us_kal16(nullptr);
  g_voices[3] = register_cmu_us_rms(nullptr);
  g_voices[4] = register_cmu_us_slt(nullptr);
}

// The speaker's own f0 mean and deviation (Hz): its clustergen model's, or the diphone
// voice's intonation targets (flite_engine.h, "Prosody").
void own_f0(cst_voice* v, float& mean, float& stddev) {
  if (const cst_val* cg = feat_val(v->features, "cg_db"); cg != nullptr) {
    const cst_cg_db* db = val_cg_db(cg);
    mean = db->f0_mean;
    stddev = db->f0_stddev;
    return;
  }
  mean = flite_get_param_float(v->features, "int_f0_target_mean", 100.0f);
  stddev = flite_get_param_float(v->features, "int_f0_target_stddev", 12.0f);
}

// Synthesises into `*out`; false when flite reported an error (cst_error() longjmps here
// instead of exit()ing). Only C calls between setjmp and a longjmp.
bool synth_guarded(cst_utterance* u) {
  jmp_buf env;
  jmp_buf* saved = cst_errjmp;
  cst_errjmp = &env;
  if (setjmp(env) != 0) {
    cst_errjmp = saved;
    return false;
  }
  utt_synth(u);
  cst_errjmp = saved;
  return true;
}

std::string reply_status(int32_t status) {
  std::string out;
  WireReplyHeader h{};
  h.magic = kReplyMagic;
  h.status = status;
  append(out, h);
  return out;
}

std::string work(const std::string& request) {
  WireRequest r{};
  if (request.size() < sizeof(r)) return reply_status(kWorkerBadRequest);
  std::memcpy(&r, request.data(), sizeof(r));
  if (r.magic != kRequestMagic || r.speaker < 0 || r.speaker >= kSpeakerCount ||
      sizeof(r) + r.text_chars != request.size() || g_voices[r.speaker] == nullptr) {
    return reply_status(kWorkerBadRequest);
  }
  const std::string text = request.substr(sizeof(r));
  cst_voice* voice = g_voices[r.speaker];
  std::srand(1);  // clustergen's excitation noise uses rand(): one fixed sequence per utterance

  cst_utterance* u = new_utterance();
  utt_set_input_text(u, text.c_str());
  utt_init(u, voice);
  float mean = 0.0f, stddev = 0.0f;
  own_f0(voice, mean, stddev);
  feat_set_float(u->features, "int_f0_target_mean",
                 mean * (1.0f + static_cast<float>(r.pitch - 50) / 100.0f));
  feat_set_float(u->features, "int_f0_target_stddev", stddev * static_cast<float>(r.range) / 50.0f);
  feat_set_float(u->features, "duration_stretch", 175.0f / static_cast<float>(r.rate_wpm));
  if (!synth_guarded(u)) return reply_status(kWorkerFliteError);
  const cst_wave* w = utt_wave(u);
  if (w == nullptr || w->num_channels != 1 || w->sample_rate <= 0) {
    return reply_status(kWorkerFliteError);
  }

  std::vector<WireSegment> segs;
  for (cst_item* s = relation_head(utt_relation(u, "Segment")); s != nullptr; s = item_next(s)) {
    WireSegment ws{};
    std::strncpy(ws.name, item_feat_string(s, "name"), sizeof(ws.name) - 1);
    ws.end_s = item_feat_float(s, "end");
    ws.stress = -1;
    if (const cst_item* ss = item_as(s, "SylStructure"); ss != nullptr) {
      const cst_item* syl = item_parent(ss);
      ws.stress = ffeature_int(s, "R:SylStructure.parent.stress");
      ws.word_start = item_prev(ss) == nullptr && syl != nullptr && item_prev(syl) == nullptr;
    }
    segs.push_back(ws);
  }
  WireReplyHeader h{};
  h.magic = kReplyMagic;
  h.status = kWorkerOk;
  h.sample_rate = w->sample_rate;
  h.samples = static_cast<uint64_t>(w->num_samples);
  h.segments = segs.size();
  std::string out;
  out.reserve(sizeof(h) + h.samples * sizeof(short) + segs.size() * sizeof(WireSegment));
  append(out, h);
  out.append(reinterpret_cast<const char*>(w->samples), h.samples * sizeof(short));
  out.append(reinterpret_cast<const char*>(segs.data()), segs.size() * sizeof(WireSegment));
  return out;  // the worker exits: no delete_utterance needed
}

// ---- The caller side. ----

struct Segment {
  std::string phone;
  double end_s;
  int stress;
  bool word_start;
};

struct Parsed {
  int sample_rate = 0;
  std::vector<short> samples;
  std::vector<Segment> segments;
};

Expected<Parsed> parse_reply(const std::string& reply, const std::string& what) {
  WireReplyHeader h{};
  if (reply.size() < sizeof(h)) return Error(Errc::kCorrupt, what + ": short flite reply");
  std::memcpy(&h, reply.data(), sizeof(h));
  if (h.magic != kReplyMagic) return Error(Errc::kCorrupt, what + ": bad flite reply");
  if (h.status == kWorkerBadRequest) {
    return Error(Errc::kInternal, what + ": the flite worker refused the request");
  }
  if (h.status != kWorkerOk) {
    return Error(Errc::kInternal, what + ": flite reported an error while synthesising");
  }
  if (h.sample_rate < 4000 || h.sample_rate > 96000 || h.samples > (uint64_t{1} << 31) ||
      h.segments > (uint64_t{1} << 20) ||
      reply.size() != sizeof(h) + h.samples * sizeof(short) + h.segments * sizeof(WireSegment)) {
    return Error(Errc::kCorrupt, what + ": flite reply of inconsistent size");
  }
  Parsed p;
  p.sample_rate = h.sample_rate;
  p.samples.resize(h.samples);
  std::memcpy(p.samples.data(), reply.data() + sizeof(h), h.samples * sizeof(short));
  const char* seg_data = reply.data() + sizeof(h) + h.samples * sizeof(short);
  double last = 0.0;
  for (uint64_t i = 0; i < h.segments; ++i) {
    WireSegment ws{};
    std::memcpy(&ws, seg_data + i * sizeof(WireSegment), sizeof(ws));
    ws.name[sizeof(ws.name) - 1] = '\0';
    if (!std::isfinite(ws.end_s) || ws.end_s < last) {
      return Error(Errc::kCorrupt, what + ": flite segment " + std::to_string(i) + " (" + ws.name +
                                       ") ends at " + std::to_string(ws.end_s) +
                                       " s, before the previous one");
    }
    last = ws.end_s;
    p.segments.push_back({ws.name, ws.end_s, ws.stress, ws.word_start != 0});
  }
  return p;
}

// The timeline of flite_engine.h, "How the timings relate".
Expected<std::vector<Phoneme>> build_phonemes(const Parsed& parsed, double duration_s,
                                              const std::string& what) {
  const std::vector<Segment>& segs = parsed.segments;
  std::vector<Phoneme> out;
  bool word_pending = false;
  double start = 0.0;
  for (std::size_t i = 0; i < segs.size(); ++i) {
    const Segment& s = segs[i];
    auto sym = cmu_phone_symbol(s.phone, s.stress > 0 ? 1 : 0);
    if (!sym.ok()) {
      return Error(Errc::kInternal, what + ": flite phone \"" + s.phone + "\" (segment " +
                                        std::to_string(i) +
                                        ") has no inventory symbol: " + sym.error().message());
    }
    const bool pause = *sym == "_";
    word_pending = word_pending || (s.word_start && !pause);
    const double b = std::min(start, duration_s);
    const double e = i + 1 == segs.size() ? duration_s : std::clamp(s.end_s, b, duration_s);
    start = std::max(start, s.end_s);
    if (e <= b) continue;  // zero length: dropped
    if (pause && !out.empty() && out.back().symbol == "_") {
      out.back().end_s = e;  // merge pauses
      continue;
    }
    Phoneme p;
    p.symbol = *sym;
    p.start_s = p.event_s = b;
    p.end_s = e;
    const PhonemeInfo& info = phoneme_info(p.symbol);
    if (info.vowel || info.manner == Manner::kSyllabic) {
      p.stress = s.stress == 1 ? 2 : s.stress == 2 ? 1 : 0;  // flite 1 stressed, 2 secondary
    }
    if (!pause && word_pending) {
      p.word_start = true;
      word_pending = false;
    }
    out.push_back(std::move(p));
  }
  if (out.empty()) {
    Phoneme p;
    p.symbol = "_";
    p.end_s = duration_s;
    out.push_back(p);
  }
  out.back().end_s = duration_s;
  // Voiceless stops and affricates start where the previous sound has died away (the closure
  // silence), which flite puts inside the stop's segment, up to 60 ms after its start.
  for (std::size_t i = 1; i < out.size(); ++i) {
    const PhonemeInfo& info = phoneme_info(out[i].symbol);
    if ((info.manner != Manner::kStop && info.manner != Manner::kAffricate) || info.voiced ||
        out[i - 1].symbol == "_") {
      continue;
    }
    const double upper = std::min(out[i].end_s - 0.005, out[i].start_s + 0.060);
    const double onset =
        detail::closure_onset(parsed.samples, parsed.sample_rate, out[i].start_s, upper);
    if (onset > out[i].start_s && onset < out[i].end_s) {
      out[i].start_s = out[i].event_s = onset;
      out[i - 1].end_s = onset;
    }
  }
  return out;
}

std::string phoneme_string(const std::vector<Segment>& segs) {
  std::string s;
  for (const Segment& seg : segs) {
    if (!s.empty()) s += ' ';
    s += seg.phone;
    if (seg.stress >= 0 && cmu_phone_symbol(seg.phone, 1).ok() &&
        phoneme_info(*cmu_phone_symbol(seg.phone, 1)).vowel) {
      s += std::to_string(seg.stress);
    }
  }
  return s;
}

class FliteEngine final : public SpeechEngine {
 public:
  explicit FliteEngine(std::unique_ptr<detail::ForkServer> server) : server_(std::move(server)) {}
  Engine engine() const override { return Engine::kFlite; }
  std::vector<std::string> speakers() const override {
    std::vector<std::string> out;
    for (const FliteSpeaker& s : kSpeakers) out.emplace_back(s.name);
    return out;
  }
  Expected<Utterance> synthesize(const std::string& text, const Voice& voice) const override;

 private:
  std::unique_ptr<detail::ForkServer> server_;
};

Expected<Utterance> FliteEngine::synthesize(const std::string& text, const Voice& voice) const {
  MT_RETURN_IF_ERROR(validate_voice(voice));
  if (voice.engine != Engine::kFlite) {
    return Error(Errc::kInvalidArgument, "voice \"" + voice.name + "\" is a " +
                                             engine_name(voice.engine) + " voice, not flite's");
  }
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) {
    return Error(Errc::kInvalidArgument, "nothing to say: empty text for voice " + voice.name);
  }
  const int speaker = speaker_index(voice.variant);
  if (speaker < 0) {
    return Error(Errc::kNotFound,
                 "voice \"" + voice.name + "\": flite has no speaker \"" + voice.variant +
                     "\" (this build has awb kal kal16 rms slt, from Debian's libflite1 / "
                     "flite1-dev)");
  }
  const std::string what = "synthesising with voice " + voice.describe();
  WireRequest r{kRequestMagic, speaker,        voice.pitch,
                voice.range,   voice.rate_wpm, static_cast<uint32_t>(text.size())};
  std::string request;
  append(request, r);
  request += text;
  auto reply = server_->call(request, what);
  if (!reply.ok()) return reply.error();
  auto parsed = parse_reply(*reply, what);
  if (!parsed.ok()) return parsed.error();
  if (parsed->samples.empty()) {
    return Error(Errc::kInternal, what + ": flite gave no audio for \"" + text + "\"");
  }

  sim::AudioClip native;
  native.sample_rate = parsed->sample_rate;
  native.channels = 1;
  native.samples.resize(parsed->samples.size());
  for (std::size_t i = 0; i < parsed->samples.size(); ++i) {
    native.samples[i] = static_cast<float>(parsed->samples[i]) / 32768.0f;
  }
  auto clip16 = sim::convert_clip(native, kSpeechSampleRate, 1);
  if (!clip16.ok()) return clip16.error().context(what);
  for (float& s : clip16->samples) s = std::clamp(s, -1.0f, 1.0f);  // resampler overshoot

  Utterance u;
  u.audio = std::move(clip16).value();
  u.text = text;
  u.voice = voice;
  u.phoneme_string = phoneme_string(parsed->segments);
  auto phonemes = build_phonemes(*parsed, u.duration_s(), what);
  if (!phonemes.ok()) return phonemes.error();
  u.phonemes = std::move(phonemes).value();
  return u;
}

std::mutex g_init_mutex;
FliteEngine* g_engine = nullptr;  // never deleted: the helper lives as long as the process

}  // namespace

std::span<const FliteSpeaker> flite_speakers() { return kSpeakers; }

Expected<const SpeechEngine*> flite_engine() {
  std::lock_guard<std::mutex> lock(g_init_mutex);
  if (g_engine == nullptr) {
    auto server = detail::ForkServer::start("flite", register_voices, work);
    if (!server.ok()) return server.error().context("starting the flite engine");
    g_engine = new FliteEngine(std::move(server).value());
    MT_LOG(kDebug) << "talker: flite " << FLITE_PROJECT_VERSION << " helper process started";
  }
  return static_cast<const SpeechEngine*>(g_engine);
}

}  // namespace mt::talker
