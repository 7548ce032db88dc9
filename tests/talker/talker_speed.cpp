// Measures speech synthesis speed: seconds of audio per second of CPU and of wall time, with
// one or more threads (each synthesize() call runs in its own forked espeak-ng worker).
//   talker_speed [seconds-of-audio (default 300)] [threads (default 1)]
#include <sys/resource.h>
#include <sys/time.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <thread>
#include <vector>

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
    std::fprintf(stderr, "usage: talker_speed [seconds-of-audio > 0] [threads 1..64]\n");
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
  const auto& bank = voice_bank();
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
      }
    });
  }
  for (auto& th : pool) th.join();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = cpu_seconds() - c0;
  std::printf(
      "threads %d: %d utterances, %.1f s of audio, %.2f s wall, %.2f s CPU "
      "(self + workers): %.0fx real time per CPU second, %.0fx wall; "
      "4 h of audio would take %.0f s wall; %d failures\n",
      threads, utterances.load(), audio.load(), wall, cpu, audio.load() / cpu, audio.load() / wall,
      4 * 3600.0 / (audio.load() / wall), failures.load());
  return failures.load() == 0 ? 0 : 1;
}
