// Measures the talker's speed: speech synthesis (seconds of audio per second of wall time, with
// one or more threads; each synthesize() call runs in an espeak-ng worker process, forked by
// the synthesizer's helper process, so its CPU time is not this process's), then the
// animation of that speech (microseconds per 1/30 s frame, one thread, with the face model).
//   talker_speed [seconds-of-audio (default 300)] [threads (default 1)] [voices]
// voices: "bank" (default: the voice bank), "flite" (flite's speakers in turn) or "flite:SPEAKER",
// "festival" (festival's kal_diphone, ked_diphone and cmu_us_slt_arctic_hts) or "festival:SPEAKER".
#include <sys/resource.h>
#include <sys/time.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "mt/facekit/face_model.h"
#include "mt/talker/animation.h"
#include "mt/talker/festival_engine.h"
#include "mt/talker/flite_engine.h"
#include "mt/talker/sentences.h"
#include "mt/talker/speech.h"

namespace {
double cpu_seconds() {
  rusage self{}, kids{};
  getrusage(RUSAGE_SELF, &self);
  getrusage(RUSAGE_CHILDREN, &kids);
  auto s = [](const timeval& t) { return t.tv_sec + t.tv_usec / 1e6; };
  return s(self.ru_utime) + s(self.ru_stime) + s(kids.ru_utime) + s(kids.ru_stime);
}
}  // namespace

int main(int argc, char** argv) {
  using namespace mt::talker;
  const double target = argc > 1 ? std::atof(argv[1]) : 300.0;
  const int threads = argc > 2 ? std::atoi(argv[2]) : 1;
  if (target <= 0 || threads < 1 || threads > 64) {
    std::fprintf(stderr,
                 "usage: talker_speed [seconds-of-audio > 0] [threads 1..64] "
                 "[bank|flite|flite:SPEAKER|festival|festival:SPEAKER]\n");
    return 2;
  }
  auto words = WordList::load();
  if (!words.ok()) {
    std::fprintf(stderr, "%s\n", words.error().to_string().c_str());
    return 1;
  }
  if (auto s = Synthesizer::instance(); !s.ok()) {
    std::fprintf(stderr, "%s\n", s.error().to_string().c_str());
    return 1;
  }
  std::atomic<double> audio{0.0};
  std::atomic<int> utterances{0}, failures{0};
  std::mutex kept_mutex;
  std::vector<Utterance> kept;  // for the animation measurement
  const std::string which = argc > 3 ? argv[3] : "bank";
  std::vector<Voice> bank = voice_bank();
  if (which.rfind("flite", 0) == 0) {
    if (auto e = flite_engine(); !e.ok()) {  // forks its helper before the threads start
      std::fprintf(stderr, "%s\n", e.error().to_string().c_str());
      return 1;
    }
    bank.clear();
    for (const FliteSpeaker& f : flite_speakers()) {
      if (which != "flite" && which != std::string("flite:") + f.name) continue;
      Voice v;
      v.name = std::string("speed-") + f.name;
      v.engine = Engine::kFlite;
      v.language = f.accent;
      v.variant = f.name;
      v.gender = f.gender;
      bank.push_back(v);
    }
  } else if (which.rfind("festival", 0) == 0) {
    bank.clear();
    for (const char* f : {"kal_diphone", "ked_diphone", "cmu_us_slt_arctic_hts"}) {
      if (which != "festival" && which != std::string("festival:") + f) continue;
      Voice v;
      v.name = std::string("speed-") + f;
      v.engine = Engine::kFestival;
      v.language = "en-us";
      v.variant = f;
      v.gender = std::string(f).find("slt") != std::string::npos ? Gender::kFemale : Gender::kMale;
      bank.push_back(v);
    }
  } else if (which != "bank") {
    bank.clear();
  }
  if (bank.empty()) {
    std::fprintf(stderr, "talker_speed: no voices for \"%s\"\n", which.c_str());
    return 2;
  }
  const double c0 = cpu_seconds();
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&, t] {
      SentenceGenerator gen(1000 + t, Split::kTrain, *words);
      for (int i = 0; audio.load() < target; ++i) {
        auto u = synthesize(gen.next(), bank[(i * threads + t) % bank.size()]);
        if (!u.ok()) {
          ++failures;
          continue;
        }
        double cur = audio.load();
        while (!audio.compare_exchange_weak(cur, cur + u->duration_s())) {
        }
        ++utterances;
        std::lock_guard<std::mutex> lock(kept_mutex);
        kept.push_back(std::move(u).value());
      }
    });
  }
  for (auto& th : pool) th.join();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = cpu_seconds() - c0;
  std::printf(
      "speech (%s), threads %d: %d utterances, %.1f s of audio, %.2f s wall (%.2f s CPU in this "
      "process, the workers' not counted): %.0fx real time; 4 h of audio would take %.0f s "
      "wall; %d failures\n",
      which.c_str(), threads, utterances.load(), audio.load(), wall, cpu, audio.load() / wall,
      4 * 3600.0 / (audio.load() / wall), failures.load());

  auto dir = mt::facekit::find_facekit_dir("");
  if (!dir.ok()) {
    std::printf("animation: not measured (%s)\n", dir.error().to_string().c_str());
    return failures.load() == 0 ? 0 : 1;
  }
  auto face = mt::facekit::FaceModel::load(*dir);
  if (!face.ok()) {
    std::fprintf(stderr, "%s\n", face.error().to_string().c_str());
    return 1;
  }
  auto animator = Puppeteer::create(*face);
  if (!animator.ok()) {
    std::fprintf(stderr, "%s\n", animator.error().to_string().c_str());
    return 1;
  }
  const std::vector<float> identity(face->identity_count(), 0.0f);
  uint64_t frames = 0;
  const auto a0 = std::chrono::steady_clock::now();
  for (std::size_t i = 0; i < kept.size(); ++i) {
    auto a = animator->animate(kept[i], identity, SpeakerStyle::random(i), i);
    if (!a.ok()) {
      std::fprintf(stderr, "%s\n", a.error().to_string().c_str());
      return 1;
    }
    frames += a->frames;
  }
  const double anim = std::chrono::duration<double>(std::chrono::steady_clock::now() - a0).count();
  std::printf(
      "animation, one thread: %llu frames in %.2f s: %.1f us per frame; 4 h would take "
      "%.0f s\n",
      static_cast<unsigned long long>(frames), anim, 1e6 * anim / double(frames),
      anim / double(frames) * 4 * 3600 * 30);
  return failures.load() == 0 ? 0 : 1;
}
