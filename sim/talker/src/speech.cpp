#include "mt/talker/speech.h"

#include <dirent.h>
#include <espeak-ng/speak_lib.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <mutex>

#include "mt/core/log.h"
#include "mt/core/posix.h"
#include "mt/talker/phonemes.h"
#include "stop_closure.h"

namespace mt::talker {
namespace {

// ---- The worker (child) side: espeak-ng calls only, results into one buffer. ----

constexpr uint32_t kMagic = 0x4d54534bu;  // "MTSK"
enum WorkerStatus : int32_t { kWorkerOk = 0, kWorkerNoVoice = 1, kWorkerSynthFailed = 2 };

struct WireHeader {
  uint32_t magic;
  int32_t status;
  int32_t espeak_rc;
  int32_t pad;
  uint64_t samples;
  uint64_t events;
  uint64_t phoneme_chars;
};

struct WireEvent {
  int32_t type;
  int32_t audio_position_ms;
  char name[8];  // phoneme mnemonic, not necessarily NUL-terminated
};

struct WorkerOutput {
  std::vector<short> samples;
  std::vector<WireEvent> events;
};
WorkerOutput* g_worker = nullptr;  // set in the child only

int synth_callback(short* wav, int n, espeak_EVENT* ev) {
  if (g_worker == nullptr) return 1;  // abort: not in a worker
  if (wav != nullptr && n > 0) g_worker->samples.insert(g_worker->samples.end(), wav, wav + n);
  for (; ev != nullptr && ev->type != espeakEVENT_LIST_TERMINATED; ++ev) {
    if (ev->type != espeakEVENT_PHONEME && ev->type != espeakEVENT_WORD) continue;
    WireEvent w{};
    w.type = ev->type;
    w.audio_position_ms = ev->audio_position;
    if (ev->type == espeakEVENT_PHONEME) std::memcpy(w.name, ev->id.string, sizeof(w.name));
    g_worker->events.push_back(w);
  }
  return 0;
}

bool write_all(int fd, const void* data, std::size_t size) {
  const char* p = static_cast<const char*>(data);
  while (size > 0) {
    const ssize_t n = ::write(fd, p, size);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    p += n;
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

// One request: this header, the espeak-ng voice name, the text; the worker's result pipe
// travels with it as SCM_RIGHTS.
struct Request {
  int32_t rate_wpm, pitch, range, word_gap;
  uint32_t name_chars, text_chars;
};
constexpr std::size_t kMaxRequest = 60 * 1024;  // below the socket's default send buffer

[[noreturn]] void run_worker(int fd, const std::string& text, const std::string& espeak_name,
                             const Request& voice) {
  WorkerOutput out;
  out.samples.reserve(static_cast<std::size_t>(kEspeakSampleRate) * 8);
  out.events.reserve(512);
  g_worker = &out;
  WireHeader h{};
  h.magic = kMagic;
  std::string phonemes;
  espeak_SetSynthCallback(synth_callback);
  const espeak_ERROR vrc = espeak_SetVoiceByName(espeak_name.c_str());
  if (vrc != EE_OK) {
    h.status = kWorkerNoVoice;
    h.espeak_rc = vrc;
  } else {
    espeak_SetParameter(espeakRATE, voice.rate_wpm, 0);
    espeak_SetParameter(espeakPITCH, voice.pitch, 0);
    espeak_SetParameter(espeakRANGE, voice.range, 0);
    espeak_SetParameter(espeakWORDGAP, voice.word_gap, 0);
    espeak_SetParameter(espeakVOLUME, 100, 0);
    std::srand(1);  // breath noise uses rand(); the parent's rand() state is not ours
    const void* cursor = text.c_str();
    while (cursor != nullptr) {
      const char* ph = espeak_TextToPhonemes(&cursor, espeakCHARS_UTF8, 0);
      if (ph == nullptr) break;
      phonemes += ph;
      phonemes += ' ';
    }
    const espeak_ERROR src = espeak_Synth(text.c_str(), text.size() + 1, 0, POS_CHARACTER, 0,
                                          espeakCHARS_UTF8, nullptr, nullptr);
    h.status = src == EE_OK ? kWorkerOk : kWorkerSynthFailed;
    h.espeak_rc = src;
  }
  h.samples = out.samples.size();
  h.events = out.events.size();
  h.phoneme_chars = phonemes.size();
  const bool ok = write_all(fd, &h, sizeof(h)) &&
                  write_all(fd, out.samples.data(), out.samples.size() * sizeof(short)) &&
                  write_all(fd, out.events.data(), out.events.size() * sizeof(WireEvent)) &&
                  write_all(fd, phonemes.data(), phonemes.size());
  ::_exit(ok ? 0 : 3);  // no atexit handlers, no static destructors, no leak check in the child
}

// ---- The helper ("zygote") process: forks one worker per request. ----
//
// fork() in a multi-threaded process copies only the calling thread; a lock another thread
// held at that moment (the allocator's, under AddressSanitizer whose allocator has no fork
// handlers in GCC 12) stays locked in the child for ever. So the process forks once, when
// espeak-ng has been initialised (before the dataset generator starts its threads), and that
// single-threaded helper forks the workers. The helper never synthesises, so every worker
// starts from the same warm espeak-ng state.

[[noreturn]] void run_zygote(int sock) {
  // Ctrl-C, SIGTERM from systemd and the like are the parent's to handle: the helper ends
  // when the parent's end of the socket closes, whatever way the parent ends.
  for (const int sig : {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGPIPE}) ::signal(sig, SIG_IGN);
  ::signal(SIGCHLD, SIG_IGN);  // workers are reaped by the kernel
  sigset_t none;
  sigemptyset(&none);
  ::sigprocmask(SIG_SETMASK, &none, nullptr);
  // Keep no descriptor of the parent's (pipes a caller waits to see closed, devices, segments).
  if (sock != 3) {
    ::dup2(sock, 3);
    sock = 3;
  }
  ::close_range(4, ~0u, 0);
  const int null_fd = ::open("/dev/null", O_RDWR);
  if (null_fd >= 0) {
    ::dup2(null_fd, 0);
    ::dup2(null_fd, 1);
    if (null_fd > 3) ::close(null_fd);
  }
  std::vector<char> buf(kMaxRequest);
  for (;;) {
    iovec iov{buf.data(), buf.size()};
    alignas(cmsghdr) char control[CMSG_SPACE(sizeof(int))];
    msghdr msg{};
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof(control);
    const ssize_t n = ::recvmsg(sock, &msg, MSG_CMSG_CLOEXEC);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) ::_exit(0);  // the parent is gone
    int fd = -1;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_RIGHTS) {
        std::memcpy(&fd, CMSG_DATA(c), sizeof(int));
      }
    }
    Request r{};
    if (fd < 0) continue;
    if (static_cast<std::size_t>(n) < sizeof(r)) {
      ::close(fd);  // the caller reads "ended early"
      continue;
    }
    std::memcpy(&r, buf.data(), sizeof(r));
    if (sizeof(r) + r.name_chars + r.text_chars != static_cast<std::size_t>(n)) {
      ::close(fd);
      continue;
    }
    const pid_t pid = ::fork();
    if (pid == 0) {
      ::close(sock);
      const std::string name(buf.data() + sizeof(r), r.name_chars);
      const std::string text(buf.data() + sizeof(r) + r.name_chars, r.text_chars);
      run_worker(fd, text, name, r);
    }
    ::close(fd);  // fork failed: the caller reads "ended early"
  }
}

// ---- The parent side. ----

Status read_all(int fd, void* data, std::size_t size, const std::string& what) {
  char* p = static_cast<char*>(data);
  while (size > 0) {
    const ssize_t n = ::read(fd, p, size);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return errno_error("read", what, errno);
    if (n == 0)
      return Error(Errc::kInternal, what +
                                        ": the espeak-ng worker ended before sending its result "
                                        "(it crashed or could not be forked)");
    p += n;
    size -= static_cast<std::size_t>(n);
  }
  return Status::Ok();
}

struct RawResult {
  WireHeader header{};
  std::vector<short> samples;
  std::vector<WireEvent> events;
  std::string phonemes;
};

Status read_result(int fd, RawResult& r, const std::string& what) {
  MT_RETURN_IF_ERROR(read_all(fd, &r.header, sizeof(r.header), what));
  if (r.header.magic != kMagic || r.header.samples > (uint64_t{1} << 32) ||
      r.header.events > (uint64_t{1} << 24) || r.header.phoneme_chars > (uint64_t{1} << 24)) {
    return Error(Errc::kCorrupt, what + ": bad reply from the espeak-ng worker");
  }
  r.samples.resize(r.header.samples);
  r.events.resize(r.header.events);
  r.phonemes.resize(r.header.phoneme_chars);
  MT_RETURN_IF_ERROR(read_all(fd, r.samples.data(), r.samples.size() * sizeof(short), what));
  MT_RETURN_IF_ERROR(read_all(fd, r.events.data(), r.events.size() * sizeof(WireEvent), what));
  return read_all(fd, r.phonemes.data(), r.phonemes.size(), what);
}

bool is_regular_file(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

// Stress marks from espeak_TextToPhonemes(): "'" primary and "," secondary stand before the
// vowel they belong to. Walks the string alongside the synthesised phonemes; a symbol that
// cannot be found nearby (rare: synthesis-time allophones) keeps stress 0.
int assign_stress(std::vector<Phoneme>& phonemes, const std::string& ps) {
  std::size_t cur = 0;
  int pending = 0;
  int misses = 0;
  for (Phoneme& p : phonemes) {
    if (p.symbol == "_") continue;
    auto scan_marks = [&](std::size_t from, std::size_t to) {
      for (std::size_t i = from; i < to; ++i) {
        if (ps[i] == '\'') pending = 2;
        if (ps[i] == ',') pending = 1;
      }
    };
    std::size_t at = cur;
    while (at < ps.size() && (ps[at] == ' ' || ps[at] == '\'' || ps[at] == ',' || ps[at] == '%' ||
                              ps[at] == '=' || ps[at] == '\n')) {
      ++at;
    }
    std::size_t found = std::string::npos;
    if (ps.compare(at, p.symbol.size(), p.symbol) == 0) {
      found = at;
    } else {
      const std::size_t f = ps.find(p.symbol, at);
      if (f != std::string::npos && f - at <= 8) found = f;
    }
    if (found == std::string::npos) {
      ++misses;
      continue;
    }
    scan_marks(cur, found);
    cur = found + p.symbol.size();
    const PhonemeInfo& info = phoneme_info(p.symbol);
    if (info.vowel || info.manner == Manner::kSyllabic) {
      p.stress = pending;
      pending = 0;
    }
  }
  return misses;
}

std::vector<Phoneme> build_phonemes(const RawResult& r, double duration_s) {
  struct Mark {
    std::string symbol;
    double t;
    bool word_start;
  };
  std::vector<Mark> marks;
  bool word_pending = false;
  for (const WireEvent& e : r.events) {
    if (e.type == espeakEVENT_WORD) {
      word_pending = true;
      continue;
    }
    std::string sym(e.name, strnlen(e.name, sizeof(e.name)));
    if (sym.empty()) continue;
    const bool pause = is_pause_symbol(sym);
    marks.push_back({pause ? "_" : sym, e.audio_position_ms / 1000.0, !pause && word_pending});
    if (!pause) word_pending = false;
  }
  std::vector<Phoneme> out;
  auto push = [&](const std::string& sym, double start, double end, bool word_start) {
    start = std::clamp(start, 0.0, duration_s);
    end = std::clamp(end, start, duration_s);
    if (end <= start) return;  // zero length: dropped
    if (!out.empty() && sym == "_" && out.back().symbol == "_") {
      out.back().end_s = end;  // merge pauses
      return;
    }
    Phoneme p;
    p.symbol = sym;
    p.start_s = p.event_s = start;
    p.end_s = end;
    p.word_start = word_start;
    out.push_back(std::move(p));
  };
  if (marks.empty() || marks.front().t > 0.0) {
    push("_", 0.0, marks.empty() ? duration_s : marks.front().t, false);
  }
  for (std::size_t i = 0; i < marks.size(); ++i) {
    const double end = i + 1 < marks.size() ? marks[i + 1].t : duration_s;
    push(marks[i].symbol, marks[i].t, end, marks[i].word_start);
  }
  if (!out.empty() && out.back().end_s < duration_s) out.back().end_s = duration_s;
  // Move voiceless stop closures out of the previous phoneme.
  for (std::size_t i = 1; i < out.size(); ++i) {
    const Manner m = phoneme_info(out[i].symbol).manner;
    if (m != Manner::kStop && m != Manner::kAffricate) continue;
    const double start = detail::closure_start(r.samples, kEspeakSampleRate, out[i].start_s,
                                               out[i - 1].start_s + 0.010);
    if (start < out[i].start_s) {
      out[i].start_s = start;
      out[i - 1].end_s = start;
    }
  }
  return out;
}

std::mutex g_init_mutex;
Synthesizer* g_instance = nullptr;  // never deleted: espeak-ng lives as long as the process
std::string g_init_request;         // the data_path given to the successful initialisation

void terminate_espeak() { espeak_Terminate(); }

}  // namespace

Expected<Synthesizer*> Synthesizer::instance(const SpeechConfig& config) {
  // Check the path first, so that a bad path is reported the same way before and after
  // initialisation (espeak-ng itself silently falls back to its default path).
  std::string init_arg;  // what espeak_Initialize() gets: the folder containing espeak-ng-data
  if (!config.data_path.empty()) {
    const std::string& p = config.data_path;
    if (is_regular_file(p + "/espeak-ng-data/phontab")) {
      init_arg = p;
    } else if (is_regular_file(p + "/phontab")) {
      init_arg = p;  // espeak-ng accepts the data folder itself too
    } else {
      return Error(Errc::kNotFound, "no espeak-ng data in " + p + " (looked for " + p +
                                        "/phontab and " + p + "/espeak-ng-data/phontab)");
    }
  }
  std::lock_guard<std::mutex> lock(g_init_mutex);
  if (g_instance != nullptr) {
    if (!config.data_path.empty() && config.data_path != g_init_request) {
      return Error(Errc::kBusy, "espeak-ng is already initialised from " + g_instance->data_path_ +
                                    "; it cannot be re-initialised from " + config.data_path);
    }
    return g_instance;
  }
  // Synchronous mode: no threads of espeak-ng's own, which fork() would not carry over.
  const int rate = espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 200,
                                     init_arg.empty() ? nullptr : init_arg.c_str(),
                                     espeakINITIALIZE_PHONEME_EVENTS | espeakINITIALIZE_DONT_EXIT);
  const char* used = nullptr;
  espeak_Info(&used);
  const std::string where = used != nullptr ? used : "(unknown)";
  if (rate != kEspeakSampleRate) {
    const std::string asked = init_arg.empty() ? "espeak-ng's default data path" : init_arg;
    return Error(Errc::kNotFound, "espeak-ng could not initialise from " + asked + " (data path " +
                                      where + "; espeak_Initialize returned " +
                                      std::to_string(rate) + ", expected " +
                                      std::to_string(kEspeakSampleRate) + " Hz)");
  }
  // Warm-up that every worker inherits: the voice list (espeak-ng otherwise scans the voices
  // folder, some 400 files, on every voice selection) and the English dictionary and phoneme
  // tables. Selecting a voice does not touch the wave generator, so workers still start
  // from one fixed state.
  espeak_ListVoices(nullptr);
  if (espeak_SetVoiceByName("en-us") != EE_OK) {
    return Error(Errc::kNotFound, "espeak-ng data in " + where + " has no en-us voice");
  }
  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv) != 0) {
    return errno_error("socketpair", "starting the espeak-ng helper process", errno);
  }
  const pid_t helper = ::fork();
  if (helper < 0) {
    const int e = errno;
    ::close(sv[0]);
    ::close(sv[1]);
    return errno_error("fork", "starting the espeak-ng helper process", e);
  }
  if (helper == 0) {
    ::close(sv[0]);
    run_zygote(sv[1]);
  }
  ::close(sv[1]);
  auto* s = new Synthesizer();
  s->data_path_ = where;
  s->helper_fd_ = sv[0];
  g_instance = s;
  g_init_request = config.data_path;
  std::atexit(terminate_espeak);
  MT_LOG(kDebug) << "talker: espeak-ng " << espeak_Info(nullptr) << " initialised from " << where;
  return g_instance;
}

Expected<Utterance> Synthesizer::synthesize(const std::string& text, const Voice& voice) const {
  MT_RETURN_IF_ERROR(validate_voice(voice));
  if (voice.engine != Engine::kEspeak) {
    return Error(Errc::kInvalidArgument, "voice \"" + voice.name + "\" is a " +
                                             engine_name(voice.engine) + " voice, not espeak-ng's");
  }
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) {
    return Error(Errc::kInvalidArgument, "nothing to say: empty text for voice " + voice.name);
  }
  if (!voice.variant.empty() && !is_regular_file(data_path_ + "/voices/!v/" + voice.variant)) {
    return Error(Errc::kNotFound, "voice \"" + voice.name + "\": espeak-ng has no variant \"" +
                                      voice.variant + "\" (no file " + data_path_ + "/voices/!v/" +
                                      voice.variant + ")");
  }
  const std::string what = "synthesising with voice " + voice.describe();
  const std::string name = voice.espeak_name();
  if (sizeof(Request) + name.size() + text.size() > kMaxRequest) {
    return Error(Errc::kInvalidArgument,
                 what + ": the text is " + std::to_string(text.size()) + " bytes, more than the " +
                     std::to_string(kMaxRequest / 1024) + " KiB one call takes; split it");
  }
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return errno_error("pipe2", what, errno);
  UniqueFd rd(fds[0]), wr(fds[1]);
  Request r{voice.rate_wpm,
            voice.pitch,
            voice.range,
            voice.word_gap,
            static_cast<uint32_t>(name.size()),
            static_cast<uint32_t>(text.size())};
  std::string payload(reinterpret_cast<const char*>(&r), sizeof(r));
  payload += name;
  payload += text;
  iovec iov{payload.data(), payload.size()};
  alignas(cmsghdr) char control[CMSG_SPACE(sizeof(int))] = {};
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control;
  msg.msg_controllen = sizeof(control);
  cmsghdr* c = CMSG_FIRSTHDR(&msg);
  c->cmsg_level = SOL_SOCKET;
  c->cmsg_type = SCM_RIGHTS;
  c->cmsg_len = CMSG_LEN(sizeof(int));
  const int wfd = wr.get();
  std::memcpy(CMSG_DATA(c), &wfd, sizeof(int));
  ssize_t sent;
  do {
    sent = ::sendmsg(helper_fd_, &msg, MSG_NOSIGNAL);  // one datagram: atomic across threads
  } while (sent < 0 && errno == EINTR);
  if (sent < 0) {
    if (errno == EPIPE || errno == ECONNRESET) {
      return Error(Errc::kInternal, what + ": the espeak-ng helper process has ended");
    }
    return errno_error("sendmsg", what, errno);
  }
  wr.reset();  // the worker holds the only write end now: EOF when it ends
  RawResult raw;
  MT_RETURN_IF_ERROR(read_result(rd.get(), raw, what));
  if (raw.header.status == kWorkerNoVoice) {
    return Error(Errc::kNotFound, "voice \"" + voice.name + "\": espeak-ng has no voice \"" +
                                      voice.espeak_name() + "\" (language \"" + voice.language +
                                      "\"; espeak_SetVoiceByName returned " +
                                      std::to_string(raw.header.espeak_rc) + ")");
  }
  if (raw.header.status != kWorkerOk || raw.samples.empty()) {
    return Error(Errc::kInternal, what + ": espeak_Synth returned " +
                                      std::to_string(raw.header.espeak_rc) + " after " +
                                      std::to_string(raw.samples.size()) + " samples");
  }

  sim::AudioClip clip22;
  clip22.sample_rate = kEspeakSampleRate;
  clip22.channels = 1;
  clip22.samples.resize(raw.samples.size());
  for (std::size_t i = 0; i < raw.samples.size(); ++i) {
    clip22.samples[i] = static_cast<float>(raw.samples[i]) / 32768.0f;
  }
  // hal::Resampler through convert_clip(): whole clip, flushed, trimmed to
  // round(n * 16000 / 22050) samples.
  auto clip16 = sim::convert_clip(clip22, kSpeechSampleRate, 1);
  if (!clip16.ok()) return clip16.error().context(what);

  Utterance u;
  u.audio = std::move(clip16).value();
  u.text = text;
  u.voice = voice;
  u.phoneme_string = raw.phonemes;
  u.espeak_frames = raw.samples.size();
  u.phonemes = build_phonemes(raw, u.duration_s());
  const int misses = assign_stress(u.phonemes, raw.phonemes);
  if (misses > 0) {
    MT_LOG(kDebug) << "talker: " << misses << " phonemes of \"" << text
                   << "\" not found in the phoneme string; their stress is 0";
  }
  return u;
}

std::vector<std::string> Synthesizer::speakers() const {
  std::vector<std::string> out;
  const std::string dir = data_path_ + "/voices/!v";
  if (DIR* d = ::opendir(dir.c_str())) {
    while (const dirent* e = ::readdir(d)) {
      if (e->d_name[0] != '.' && is_regular_file(dir + "/" + e->d_name)) out.emplace_back(e->d_name);
    }
    ::closedir(d);
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace mt::talker
