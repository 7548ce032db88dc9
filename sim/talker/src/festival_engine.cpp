#include "mt/talker/festival_engine.h"

#include <dirent.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "mt/core/log.h"
#include "mt/core/posix.h"
#include "mt/sim/wav_file.h"
#include "mt/talker/festival_engine_testing.h"
#include "mt/talker/phonemes.h"

extern char** environ;

namespace mt::talker {
namespace {

constexpr const char* kVoicesRoot = "/usr/share/festival/voices";
constexpr std::size_t kMaxText = 60 * 1024;
constexpr int kMaxWorkersPerSpeaker = 8;
constexpr auto kStartTimeout = std::chrono::seconds(60);
constexpr auto kBaseTimeout = std::chrono::seconds(30);
constexpr auto kTimeoutPerByte = std::chrono::milliseconds(20);

// The request loop festival runs (festival_engine.h, "Process model"). Every line the parent
// reads starts with "#MT ": S(egment) name end stress first-of-word, E(nd) id, X (failed) id,
// READY synth-method, FAIL. Everything a request depends on is set from the voice's own values
// saved at load (mt.init), so a request's result does not depend on the ones before it.
constexpr const char* kServerScheme = R"scheme(
(define (mt.first_in_word s)
  (let ((ss (item.relation s 'SylStructure)))
    (if (and ss (not (item.prev ss)) (not (item.prev (item.parent ss)))) 1 0)))
(define (mt.scale params mean_k std_k)
  (mapcar
   (lambda (p)
     (cond ((member (car p) '(target_f0_mean f0_mean)) (list (car p) (* mean_k (cadr p))))
           ((member (car p) '(target_f0_std f0_std)) (list (car p) (* std_k (cadr p))))
           (t p)))
   params))
(define (mt.init)
  (set! mt.own_stretch (Param.get 'Duration_Stretch))
  (if (not mt.own_stretch) (set! mt.own_stretch 1.0))
  (set! mt.own_lr (if (boundp 'int_lr_params) int_lr_params nil))
  (set! mt.own_simple (if (boundp 'int_simple_params) int_simple_params nil))
  (set! mt.own_hts (if (and (boundp 'hts_engine_params)
                            (string-equal "HTS" (format nil "%s" (Param.get 'Synth_Method))))
                       hts_engine_params nil)))
(define (mt.say id text stretch mean_k std_k wavfile)
  (if mt.own_hts
      (set! hts_engine_params (append mt.own_hts (list (list "-r" (/ 1.0 stretch)))))
      (Parameter.set 'Duration_Stretch (* mt.own_stretch stretch)))
  (if mt.own_lr (set! int_lr_params (mt.scale mt.own_lr mean_k std_k)))
  (if mt.own_simple (set! int_simple_params (mt.scale mt.own_simple mean_k std_k)))
  (let ((u (utt.synth (eval (list 'Utterance 'Text text)))))
    (utt.save.wave u wavfile 'riff)
    (mapcar
     (lambda (s)
       (format t "#MT S %s %f %s %d\n" (item.name s) (item.feat s "end")
               (item.feat s "R:SylStructure.parent.stress") (mt.first_in_word s)))
     (utt.relation.items u 'Segment))
    (format t "#MT E %d\n" id)))
(define (mt.req id text stretch mean_k std_k wavfile)
  (unwind-protect (mt.say id text stretch mean_k std_k wavfile) (format t "#MT X %d\n" id))
  (fflush nil))
)scheme";

// ---- Small wrappers. ----

bool is_dir(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}
bool is_file(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

std::vector<std::string> list_dir(const std::string& dir) {
  std::vector<std::string> out;
  if (DIR* d = ::opendir(dir.c_str())) {
    while (const dirent* e = ::readdir(d)) {
      if (e->d_name[0] != '.') out.emplace_back(e->d_name);
    }
    ::closedir(d);
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The festival program: the first executable "festival" on $PATH (else /usr/bin).
std::string find_festival() {
  const char* path_env = std::getenv("PATH");
  std::string path = path_env != nullptr && *path_env != '\0' ? path_env : "/usr/bin:/bin";
  std::size_t from = 0;
  while (from <= path.size()) {
    std::size_t to = path.find(':', from);
    if (to == std::string::npos) to = path.size();
    std::string dir = path.substr(from, to - from);
    if (dir.empty()) dir = ".";
    const std::string cand = dir + "/festival";
    if (is_file(cand) && ::access(cand.c_str(), X_OK) == 0) return cand;
    from = to + 1;
  }
  return "";
}

// The voice folder of `speaker` (voices/<language>/<speaker> with festvox/<speaker>.scm).
std::string voice_dir(const std::string& speaker) {
  for (const std::string& lang : list_dir(kVoicesRoot)) {
    const std::string dir = std::string(kVoicesRoot) + "/" + lang + "/" + speaker;
    if (is_file(dir + "/festvox/" + speaker + ".scm")) return dir;
  }
  return "";
}

// A Scheme string literal of `s` (quotes and backslashes escaped).
std::string scheme_string(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

std::string fixed(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::fixed, 6);
  return std::string(buf, r.ptr);
}

// Whole-buffer send on a socket; MSG_NOSIGNAL so that a dead worker is an error, not SIGPIPE.
Status send_all(int fd, const std::string& data, const std::string& what) {
  const char* p = data.data();
  std::size_t left = data.size();
  while (left > 0) {
    const ssize_t n = ::send(fd, p, left, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return errno_error("send", what, errno);
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  return Status::Ok();
}

// ---- One festival process. ----

struct Worker {
  pid_t pid = -1;
  UniqueFd sock;      // festival's stdin and stdout
  UniqueFd log;       // festival's stderr (an unlinked file)
  std::string wav;    // where it writes each utterance's wave
  std::string inbox;  // bytes read but not yet consumed as lines
  bool hts = false;   // synthesised by hts_engine: pitch and range not supported
  uint64_t next_id = 1;

  ~Worker() { stop(); }
  void stop() {
    if (pid > 0) {
      ::kill(pid, SIGKILL);
      int st = 0;
      while (::waitpid(pid, &st, 0) < 0 && errno == EINTR) {
      }
      pid = -1;
    }
    sock.reset();
    log.reset();
    ::unlink(wav.c_str());
  }
  bool exited() const {
    if (pid <= 0) return true;
    int st = 0;
    return ::waitpid(pid, &st, WNOHANG) == pid;  // reaped here: stop() must not wait again
  }
  // The last part of festival's stderr, for an error message.
  std::string stderr_tail() const {
    struct stat st {};
    if (!log.valid() || ::fstat(log.get(), &st) != 0 || st.st_size <= 0) return "";
    const off_t from = std::max<off_t>(0, st.st_size - 600);
    std::string s(static_cast<std::size_t>(st.st_size - from), '\0');
    const ssize_t n = ::pread(log.get(), s.data(), s.size(), from);
    s.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
    for (char& c : s) {
      if (c == '\n' || c == '\r') c = ' ';
    }
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s.empty() ? "" : "; festival's stderr: ..." + s;
  }

  // Reads one "#MT ..." line (without the prefix); other output is skipped. kTimeout at the
  // deadline, kInternal when festival closed its output (it ended).
  Expected<std::string> read_line(std::chrono::steady_clock::time_point deadline,
                                  const std::string& what) {
    for (;;) {
      std::size_t nl;
      while ((nl = inbox.find('\n')) != std::string::npos) {
        std::string line = inbox.substr(0, nl);
        inbox.erase(0, nl + 1);
        if (line.rfind("#MT ", 0) == 0) return line.substr(4);
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) {
        return Error(Errc::kTimeout, what + ": festival (pid " + std::to_string(pid) +
                                         ") did not answer in time; killed" + stderr_tail());
      }
      pollfd p{sock.get(), POLLIN, 0};
      const int rc = ::poll(&p, 1, static_cast<int>(std::min<int64_t>(left.count(), 1000)));
      if (rc < 0 && errno == EINTR) continue;
      if (rc < 0) return errno_error("poll", what, errno);
      if (rc == 0) continue;
      char buf[8192];
      const ssize_t n = ::read(sock.get(), buf, sizeof(buf));
      if (n < 0 && (errno == EINTR || errno == EAGAIN)) continue;
      if (n < 0) return errno_error("read", what, errno);
      if (n == 0) {
        return Error(Errc::kInternal, what + ": the festival process (pid " + std::to_string(pid) +
                                          ") ended" + stderr_tail());
      }
      inbox.append(buf, static_cast<std::size_t>(n));
      if (inbox.size() > (std::size_t{64} << 20)) {
        return Error(Errc::kCorrupt, what + ": festival wrote more than 64 MiB without an answer");
      }
    }
  }
};

struct SpawnAttrs {
  posix_spawn_file_actions_t fa;
  posix_spawnattr_t attr;
  SpawnAttrs() {
    posix_spawn_file_actions_init(&fa);
    posix_spawnattr_init(&attr);
  }
  ~SpawnAttrs() {
    posix_spawn_file_actions_destroy(&fa);
    posix_spawnattr_destroy(&attr);
  }
  SpawnAttrs(const SpawnAttrs&) = delete;
  SpawnAttrs& operator=(const SpawnAttrs&) = delete;
};

// Starts `festival --pipe` with voice `speaker` loaded and the request loop defined.
Expected<std::unique_ptr<Worker>> start_worker(const std::string& program, const std::string& dir,
                                               const std::string& speaker, int serial) {
  const std::string what = "starting festival for voice " + speaker;
  auto w = std::make_unique<Worker>();
  const std::string base = dir + "/" + std::to_string(::getpid()) + "-" + std::to_string(serial);
  w->wav = base + ".wav";
  const std::string log_path = base + ".log";
  w->log.reset(::open(log_path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0600));
  if (!w->log.valid()) return errno_error("open", log_path, errno);
  ::unlink(log_path.c_str());  // the descriptors keep it; nothing is left behind
  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) {
    return errno_error("socketpair", what, errno);
  }
  w->sock.reset(sv[0]);
  UniqueFd child_end(sv[1]);

  SpawnAttrs sa;
  posix_spawn_file_actions_adddup2(&sa.fa, child_end.get(), 0);
  posix_spawn_file_actions_adddup2(&sa.fa, child_end.get(), 1);
  posix_spawn_file_actions_adddup2(&sa.fa, w->log.get(), 2);
  posix_spawn_file_actions_addclosefrom_np(&sa.fa, 3);
  // Its own process group: a terminal's Ctrl-C is the parent's to handle; the worker ends when
  // its stdin closes. Signals at their defaults and none blocked, whatever this thread has.
  sigset_t none, all;
  sigemptyset(&none);
  sigfillset(&all);
  posix_spawnattr_setsigmask(&sa.attr, &none);
  posix_spawnattr_setsigdefault(&sa.attr, &all);
  posix_spawnattr_setpgroup(&sa.attr, 0);
  posix_spawnattr_setflags(&sa.attr,
                           POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETPGROUP);
  std::string arg0 = program, arg1 = "--pipe";
  char* argv[] = {arg0.data(), arg1.data(), nullptr};
  pid_t pid = -1;
  const int rc = ::posix_spawn(&pid, program.c_str(), &sa.fa, &sa.attr, argv, environ);
  if (rc != 0) return errno_error("posix_spawn", program + " --pipe", rc);
  w->pid = pid;
  child_end.reset();

  std::string init = kServerScheme;
  init += "(unwind-protect (begin (voice_" + speaker +
          ") (mt.init) (format t \"#MT READY %s\\n\" (Param.get 'Synth_Method)))"
          " (format t \"#MT FAIL\\n\"))\n(fflush nil)\n";
  MT_RETURN_IF_ERROR(send_all(w->sock.get(), init, what));
  auto line = w->read_line(std::chrono::steady_clock::now() + kStartTimeout, what);
  if (!line.ok()) return line.error();
  if (line->rfind("READY ", 0) != 0) {
    return Error(Errc::kInternal, what + ": festival could not load the voice (voice_" + speaker +
                                      " failed" +
                                      (w->stderr_tail().empty() ? ")" : ")" + w->stderr_tail()));
  }
  w->hts = line->substr(6) == "HTS";
  return w;
}

// ---- Timeline. ----

struct Segment {
  std::string name;
  double end = 0.0;
  int stress = 0;  // festival's syllable stress: 0, 1 primary, 2 secondary
  bool first_in_word = false;
};

Expected<Segment> parse_segment(const std::string& line, const std::string& what) {
  std::istringstream in(line.substr(2));
  Segment s;
  std::string stress;
  int first = 0;
  in >> s.name >> s.end >> stress >> first;
  if (in.fail() || s.name.empty() || !std::isfinite(s.end) || s.end < 0.0 || s.end > 1e5) {
    return Error(Errc::kCorrupt, what + ": bad segment line from festival: \"" + line + "\"");
  }
  s.stress = stress == "1" ? 1 : stress == "2" ? 2 : 0;
  s.first_in_word = first == 1;
  return s;
}

double rms(const std::vector<float>& s, int64_t b, int64_t e) {
  b = std::max<int64_t>(b, 0);
  e = std::min<int64_t>(e, static_cast<int64_t>(s.size()));
  double acc = 0.0;
  for (int64_t i = b; i < e; ++i) acc += static_cast<double>(s[i]) * s[i];
  return e > b ? std::sqrt(acc / static_cast<double>(e - b)) : 0.0;
}

// Start of the closure silence of a voiceless stop whose festival boundary is `boundary_s`
// (festival_engine.h, "Voiceless stops"): the point nearest the boundary, within 40 ms and
// inside [lower_s, upper_s], where the audio turns quiet (the next 10 ms below a fifth of the
// previous phoneme's level, measured over [ref_begin_s, boundary_s - 5 ms], the 5 ms before at
// or above it). boundary_s when there is none or the previous phoneme is quiet itself.
double closure_onset(const std::vector<float>& s, int rate, double boundary_s, double lower_s,
                     double upper_s, double ref_begin_s) {
  const int64_t ms = rate / 1000;
  constexpr double kFloor = 100.0 / 32768.0;  // about -50 dBFS: quiet anyway
  const auto at = [rate](double t) { return static_cast<int64_t>(std::llround(t * rate)); };
  const int64_t boundary = at(boundary_s);
  const double ref = rms(s, std::min(at(ref_begin_s), boundary - 5 * ms), boundary - 5 * ms);
  if (ref < 2.0 * kFloor) return boundary_s;
  const double quiet = std::max(0.2 * ref, kFloor);
  const int64_t lo = at(std::max(lower_s, boundary_s - 0.040));
  const int64_t hi = at(std::min(upper_s, boundary_s + 0.040));
  int64_t best = -1;
  for (int64_t t = lo; t <= hi; t += ms) {
    if (rms(s, t, t + 10 * ms) < quiet && rms(s, t - 5 * ms, t) >= quiet &&
        (best < 0 || std::llabs(t - boundary) < std::llabs(best - boundary))) {
      best = t;
    }
  }
  return best < 0 ? boundary_s : static_cast<double>(best) / rate;
}

int phoneme_stress(int festival_stress) {
  return festival_stress == 1 ? 2 : festival_stress == 2 ? 1 : 0;
}

Expected<std::vector<Phoneme>> build_phonemes(const std::vector<Segment>& segs,
                                              const sim::AudioClip& audio, double duration_s,
                                              const std::string& what) {
  std::vector<Phoneme> out;
  double start = 0.0;
  bool word_pending = false;
  for (const Segment& seg : segs) {
    auto sym = cmu_phone_symbol(seg.name, seg.stress > 0 ? 1 : 0);
    if (!sym.ok()) {
      return Error(Errc::kInternal, what + ": festival phone \"" + seg.name +
                                        "\" has no symbol in the talker's inventory "
                                        "(phonemes.h, cmu_phone_table)");
    }
    const bool pause = *sym == "_";
    if (!pause && seg.first_in_word) word_pending = true;
    const double b = std::clamp(start, 0.0, duration_s);
    const double e = std::clamp(seg.end, b, duration_s);
    start = std::max(start, seg.end);
    if (e <= b) continue;  // zero length: dropped (its word start goes to the next phoneme)
    if (pause && !out.empty() && out.back().symbol == "_") {
      out.back().end_s = e;  // merge pauses
      continue;
    }
    Phoneme p;
    p.symbol = *sym;
    p.start_s = p.event_s = b;
    p.end_s = e;
    const PhonemeInfo& info = phoneme_info(p.symbol);
    if (info.vowel || info.manner == Manner::kSyllabic) p.stress = phoneme_stress(seg.stress);
    if (!pause) {
      p.word_start = word_pending;
      word_pending = false;
    }
    out.push_back(std::move(p));
  }
  if (out.empty() || out.front().start_s > 0.0) {
    Phoneme lead;
    lead.symbol = "_";
    lead.end_s = out.empty() ? duration_s : out.front().start_s;
    if (lead.end_s > 0.0) out.insert(out.begin(), lead);
  }
  if (!out.empty() && out.back().end_s < duration_s) {
    if (out.back().symbol == "_") {
      out.back().end_s = duration_s;
    } else {
      Phoneme tail;
      tail.symbol = "_";
      tail.start_s = tail.event_s = out.back().end_s;
      tail.end_s = duration_s;
      out.push_back(tail);
    }
  }
  // Voiceless stops start at their closure silence.
  for (std::size_t i = 1; i < out.size(); ++i) {
    const std::string& sym = out[i].symbol;
    if (sym != "p" && sym != "t" && sym != "k" && sym != "tS") continue;
    if (out[i - 1].symbol == "_") continue;  // after a pause the mouth is at rest anyway
    const double lower = out[i - 1].start_s + 0.010, upper = out[i].end_s - 0.010;
    if (upper <= lower) continue;
    const double onset = closure_onset(audio.samples, audio.sample_rate, out[i].start_s, lower,
                                       upper, std::max(out[i - 1].start_s, out[i].start_s - 0.060));
    if (onset != out[i].start_s) {
      out[i].start_s = onset;
      out[i - 1].end_s = onset;
      out[i].event_s = std::clamp(out[i].event_s, out[i].start_s, out[i].end_s);
    }
  }
  return out;
}

// ---- The engine. ----

class FestivalEngine final : public SpeechEngine {
 public:
  FestivalEngine(std::string program, std::string dir)
      : program_(std::move(program)), dir_(std::move(dir)) {
    const unsigned hw = std::thread::hardware_concurrency();
    cap_ = std::clamp(static_cast<int>(hw == 0 ? 1 : hw), 1, kMaxWorkersPerSpeaker);
  }

  Engine engine() const override { return Engine::kFestival; }

  std::vector<std::string> speakers() const override {
    std::set<std::string> out;
    for (const std::string& lang : list_dir(kVoicesRoot)) {
      const std::string ldir = std::string(kVoicesRoot) + "/" + lang;
      for (const std::string& v : list_dir(ldir)) {
        if (is_file(ldir + "/" + v + "/festvox/" + v + ".scm")) out.insert(v);
      }
    }
    return {out.begin(), out.end()};
  }

  Expected<Utterance> synthesize(const std::string& text, const Voice& voice) const override;

  std::vector<int> pids(const std::string& speaker) const {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<int> out;
    auto it = pools_.find(speaker);
    if (it == pools_.end()) return out;
    for (const Worker* w : it->second.all) out.push_back(w->pid);
    return out;
  }

 private:
  struct Pool {
    std::vector<std::unique_ptr<Worker>> idle;
    std::set<const Worker*> all;  // idle and busy
    int live = 0;                 // started or starting
    bool pitch_logged = false;
  };

  Expected<std::unique_ptr<Worker>> acquire(const std::string& speaker) const {
    std::unique_lock<std::mutex> lock(mu_);
    Pool& pool = pools_[speaker];
    for (;;) {
      while (!pool.idle.empty()) {
        std::unique_ptr<Worker> w = std::move(pool.idle.back());
        pool.idle.pop_back();
        if (!w->exited()) return w;
        // Died while idle (killed, out of memory): replaced without an error.
        MT_LOG(kWarn) << "talker: festival worker " << w->pid << " for voice " << speaker
                      << " had ended; starting a new one";
        w->pid = -1;  // reaped by exited()
        pool.all.erase(w.get());
        --pool.live;
      }
      if (pool.live < cap_) break;
      cv_.wait(lock);
    }
    ++pool.live;
    const int serial = ++serial_;
    lock.unlock();
    auto w = start_worker(program_, dir_, speaker, serial);
    lock.lock();
    if (!w.ok()) {
      --pool.live;
      cv_.notify_one();
      return w.error();
    }
    pool.all.insert(w->get());
    return w;
  }

  void release(const std::string& speaker, std::unique_ptr<Worker> w) const {
    std::lock_guard<std::mutex> lock(mu_);
    pools_[speaker].idle.push_back(std::move(w));
    cv_.notify_one();
  }

  void discard(const std::string& speaker, std::unique_ptr<Worker> w) const {
    w->stop();
    std::lock_guard<std::mutex> lock(mu_);
    Pool& pool = pools_[speaker];
    pool.all.erase(w.get());
    --pool.live;
    cv_.notify_one();
  }

  // One request on worker `w`: the segments, or an error after which `w` must be discarded.
  Expected<std::vector<Segment>> request(Worker& w, const std::string& text, const Voice& voice,
                                         const std::string& what) const {
    const double stretch = 175.0 / voice.rate_wpm;
    const double mean_k = 1.0 + (voice.pitch - 50) / 100.0;
    const double std_k = mean_k * voice.range / 50.0;
    const uint64_t id = w.next_id++;
    std::string req = "(mt.req " + std::to_string(id) + " " + scheme_string(text) + " " +
                      fixed(stretch) + " " + fixed(mean_k) + " " + fixed(std_k) + " " +
                      scheme_string(w.wav) + ")\n";
    if (::ftruncate(w.log.get(), 0) != 0) return errno_error("ftruncate", "festival's log", errno);
    MT_RETURN_IF_ERROR(send_all(w.sock.get(), req, what));
    const auto deadline = std::chrono::steady_clock::now() + kBaseTimeout +
                          kTimeoutPerByte * static_cast<int64_t>(text.size());
    std::vector<Segment> segs;
    for (;;) {
      auto line = w.read_line(deadline, what);
      if (!line.ok()) return line.error();
      if (line->rfind("S ", 0) == 0) {
        auto s = parse_segment(*line, what);
        if (!s.ok()) return s.error();
        segs.push_back(std::move(s).value());
        continue;
      }
      const std::string tail = line->size() > 2 ? line->substr(2) : "";
      if (line->rfind("E ", 0) == 0 && tail == std::to_string(id)) return segs;
      if (line->rfind("X ", 0) == 0 && tail == std::to_string(id)) {
        return Error(Errc::kInternal,
                     what + ": festival failed to synthesise the text" + w.stderr_tail());
      }
      return Error(Errc::kCorrupt, what + ": unexpected line from festival: \"" + *line + "\"");
    }
  }

  std::string program_;
  std::string dir_;  // private folder for the workers' wave files
  int cap_ = 1;
  mutable std::mutex mu_;
  mutable std::condition_variable cv_;
  mutable std::map<std::string, Pool> pools_;
  mutable int serial_ = 0;
};

Expected<Utterance> FestivalEngine::synthesize(const std::string& text, const Voice& voice) const {
  MT_RETURN_IF_ERROR(validate_voice(voice));
  if (voice.engine != Engine::kFestival) {
    return Error(Errc::kInvalidArgument, "voice \"" + voice.name + "\" is a " +
                                             engine_name(voice.engine) + " voice, not festival's");
  }
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) {
    return Error(Errc::kInvalidArgument, "nothing to say: empty text for voice " + voice.name);
  }
  if (text.size() > kMaxText) {
    return Error(Errc::kInvalidArgument,
                 "voice " + voice.name + ": the text is " + std::to_string(text.size()) +
                     " bytes, more than the " + std::to_string(kMaxText / 1024) +
                     " KiB one call takes; split it");
  }
  std::string clean = text;  // tabs and line breaks are spaces; other control characters refused
  for (std::size_t i = 0; i < clean.size(); ++i) {
    const auto c = static_cast<unsigned char>(clean[i]);
    if (c == '\t' || c == '\n' || c == '\r') {
      clean[i] = ' ';
    } else if (c < 0x20 || c == 0x7f) {
      return Error(Errc::kInvalidArgument,
                   "voice " + voice.name + ": the text has a control character (code " +
                       std::to_string(c) + ") at byte " + std::to_string(i) +
                       "; festival takes printable text only");
    }
  }
  const std::string& speaker = voice.variant;
  if (speaker.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_") != std::string::npos ||
      voice_dir(speaker).empty()) {
    const std::string pkg = festival_voice_package(speaker);
    return Error(Errc::kNotFound, "voice \"" + voice.name + "\": festival has no voice \"" +
                                      speaker + "\" (no " + kVoicesRoot + "/*/" + speaker +
                                      "/festvox/" + speaker + ".scm); " +
                                      (pkg.empty() ? "its Debian package is a festvox-* one"
                                                   : "install the Debian package " + pkg));
  }
  const std::string what =
      "synthesising with festival voice " + speaker + " (" + voice.describe() + ")";
  auto worker = acquire(speaker);
  if (!worker.ok()) return worker.error().context("voice " + voice.name);
  std::unique_ptr<Worker> w = std::move(worker).value();
  if (w->hts && (voice.pitch != 50 || voice.range != 50)) {
    std::lock_guard<std::mutex> lock(mu_);
    bool& logged = pools_[speaker].pitch_logged;
    if (!logged) {
      logged = true;
      MT_LOG(kInfo) << "talker: festival voice " << speaker
                    << " (HTS) has no pitch or range setting; pitch " << voice.pitch
                    << " and range " << voice.range << " of " << voice.name
                    << " are ignored (Voice::shift moves its pitch)";
    }
  }
  auto segs = request(*w, clean, voice, what);
  if (!segs.ok()) {
    discard(speaker, std::move(w));
    return segs.error();
  }
  auto wave = sim::read_audio_file(w->wav);
  ::unlink(w->wav.c_str());
  release(speaker, std::move(w));
  if (!wave.ok()) return wave.error().context(what);
  sim::AudioClip clip = std::move(wave).value();
  if (clip.sample_rate != kSpeechSampleRate || clip.channels != 1) {
    auto c = sim::convert_clip(clip, kSpeechSampleRate, 1);
    if (!c.ok()) return c.error().context(what);
    clip = std::move(c).value();
  }
  if (clip.frames() == 0) return Error(Errc::kInternal, what + ": festival wrote no audio");
  for (float& s : clip.samples) s = std::clamp(s, -1.0f, 1.0f);

  Utterance u;
  u.audio = std::move(clip);
  u.text = text;
  u.voice = voice;
  for (const Segment& s : *segs) {
    if (!u.phoneme_string.empty()) u.phoneme_string += ' ';
    u.phoneme_string += s.name;
    const auto sym = cmu_phone_symbol(s.name, 1);
    if (sym.ok() && phoneme_info(*sym).vowel) u.phoneme_string += std::to_string(s.stress);
  }
  auto ph = build_phonemes(*segs, u.audio, u.duration_s(), what);
  if (!ph.ok()) return ph.error();
  u.phonemes = std::move(ph).value();
  return u;
}

std::mutex g_mutex;
FestivalEngine* g_engine = nullptr;  // never deleted: its workers live as long as the process
std::string g_dir;

void remove_dir() { ::rmdir(g_dir.c_str()); }  // empty by then, or left for the OS's cleaner

}  // namespace

std::string festival_voice_package(const std::string& speaker) {
  if (speaker == "kal_diphone") return "festvox-kallpc16k";
  if (speaker == "ked_diphone") return "festvox-kdlpc16k";
  if (speaker == "cmu_us_slt_arctic_hts") return "festvox-us-slt-hts";
  return "";
}

Expected<const SpeechEngine*> festival_engine() {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (g_engine != nullptr) return static_cast<const SpeechEngine*>(g_engine);
  const std::string program = find_festival();
  if (program.empty()) {
    return Error(Errc::kNotFound,
                 "festival is not installed (no festival program on $PATH); install the Debian "
                 "package festival");
  }
  if (!is_dir(kVoicesRoot)) {
    return Error(Errc::kNotFound, std::string("festival has no voices (no ") + kVoicesRoot +
                                      "); install festvox-kallpc16k, festvox-kdlpc16k or "
                                      "festvox-us-slt-hts");
  }
  const char* tmp = std::getenv("TMPDIR");
  std::string templ =
      std::string(tmp != nullptr && *tmp != '\0' ? tmp : "/tmp") + "/mt-festival-XXXXXX";
  if (::mkdtemp(templ.data()) == nullptr) return errno_error("mkdtemp", templ, errno);
  g_dir = templ;
  std::atexit(remove_dir);
  g_engine = new FestivalEngine(program, g_dir);
  MT_LOG(kDebug) << "talker: festival engine with " << program << ", voices in " << kVoicesRoot;
  return static_cast<const SpeechEngine*>(g_engine);
}

std::vector<int> festival_worker_pids(const std::string& speaker) {
  FestivalEngine* e = nullptr;
  {
    std::lock_guard<std::mutex> lock(g_mutex);
    e = g_engine;
  }
  return e != nullptr ? e->pids(speaker) : std::vector<int>{};
}

}  // namespace mt::talker
