// Per-frame cost of the log-mel front end (the hot path runs 100 frames a second).
#include <benchmark/benchmark.h>

#include <cmath>
#include <complex>
#include <random>
#include <vector>

#include "mt/inference/mel.h"

namespace mt::inference {
namespace {

std::vector<float> noise(size_t n) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<float> dist(-0.5f, 0.5f);
  std::vector<float> x(n);
  for (float& v : x) v = dist(rng);
  return x;
}

// One 10 ms block in, one frame out: the streaming hot path.
void BM_StreamingMelFrame(benchmark::State& state) {
  auto sut = StreamingMel::create();
  if (!sut.ok()) {
    state.SkipWithError(sut.error().to_string().c_str());
    return;
  }
  const std::vector<float> audio = noise(16000);
  size_t pos = 0;
  float sink = 0.0f;
  for (auto _ : state) {
    sut->push(std::span<const float>(audio).subspan(pos, 160),
              [&](int64_t, std::span<const float> f) { sink += f[0]; });
    pos = (pos + 160) % (audio.size() - 160);
  }
  benchmark::DoNotOptimize(sink);
  state.SetItemsProcessed(state.iterations());
  state.SetLabel("frames");
}
BENCHMARK(BM_StreamingMelFrame);

void BM_RealFft1024(benchmark::State& state) {
  auto sut = RealFft::create(1024);
  const std::vector<float> x = noise(1024);
  std::vector<std::complex<float>> out(513);
  for (auto _ : state) {
    sut->forward(x, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_RealFft1024);

// Ten seconds of audio offline (1000 frames), e.g. for a file.
void BM_OfflineTenSeconds(benchmark::State& state) {
  auto sut = MelSpectrogram::create();
  const std::vector<float> audio = noise(160000);
  for (auto _ : state) {
    auto frames = sut->compute(audio);
    benchmark::DoNotOptimize(frames->data.data());
  }
  state.SetItemsProcessed(state.iterations() * sut->frame_count(160000));
}
BENCHMARK(BM_OfflineTenSeconds)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace mt::inference

BENCHMARK_MAIN();
