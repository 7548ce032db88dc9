// mt::native (no libtorch): the int8 matrix-vector products and the native decoder step,
// against plain double-precision transcriptions of what they compute. The libtorch side
// (the weights read from a model file, TorchScript as the reference) is in runtime_test.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <random>

#include "context_heads.h"
#include "int8_matrix.h"
#include "native_audio.h"
#include "native_decoder.h"

namespace mt::inference {
namespace {

std::vector<float> random_floats(size_t n, std::mt19937& rng, float lo = -1.0f, float hi = 1.0f) {
  std::uniform_real_distribution<float> d(lo, hi);
  std::vector<float> v(n);
  for (float& x : v) x = d(rng);
  return v;
}

Int8Matrix random_matrix(int rows, int cols, std::mt19937& rng) {
  const auto w = random_floats(static_cast<size_t>(rows) * cols, rng);
  const auto b = random_floats(static_cast<size_t>(rows), rng);
  return Int8Matrix::quantize(w.data(), cols, rows, cols, b.data());
}

// y = bias + scale ⊙ (Q x), in double.
std::vector<double> exact(const Int8Matrix& m, std::span<const float> x) {
  std::vector<double> y(static_cast<size_t>(m.rows));
  for (int r = 0; r < m.rows; ++r) {
    double s = 0;
    for (int i = 0; i < m.cols; ++i)
      s += double(m.q[static_cast<size_t>(r) * m.cols + i]) * double(x[static_cast<size_t>(i)]);
    y[static_cast<size_t>(r)] =
        m.bias[static_cast<size_t>(r)] + m.scale[static_cast<size_t>(r)] * s;
  }
  return y;
}

TEST(QuantizedVector, RoundsWithinHalfAStepAndKeepsZeroExact) {
  std::mt19937 rng(1);
  for (auto [lo, hi] : {std::pair{-2.0f, 3.0f}, std::pair{0.5f, 4.0f}, std::pair{-3.0f, -1.0f}}) {
    auto x = random_floats(300, rng, lo, hi);
    x[7] = 0.0f;
    QuantizedVector q;
    q.quantize(x);
    ASSERT_EQ(q.u.size(), x.size());
    EXPECT_GE(q.zero, 0);
    EXPECT_LE(q.zero, 255);
    for (size_t i = 0; i < x.size(); ++i)
      EXPECT_LE(std::abs(q.scale * float(int(q.u[i]) - q.zero) - x[i]), 0.5f * q.scale + 1e-6f)
          << "x[" << i << "] = " << x[i];
    EXPECT_EQ(int(q.u[7]), q.zero);  // 0 is representable: range always includes it
  }
  QuantizedVector z;
  z.quantize(std::vector<float>(10, 0.0f));
  EXPECT_EQ(z.scale, 1.0f);
  for (uint8_t u : z.u) EXPECT_EQ(int(u), z.zero);
}

// The integer path is exact integer arithmetic: both kernels (VNNI where the CPU has it, the
// portable loop) must give the same numbers as the formula, for every tail length.
// What a damaged model's weights can feed it (fuzz_device_model found the NaN): no undefined
// conversion (UBSan runs this), a NaN becomes the zero code, infinities a vector of zeros.
TEST(QuantizedVector, NonFiniteInputsGiveDefinedCodes) {
  QuantizedVector q;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  q.quantize(std::vector<float>{1.0f, nan, 2.0f});
  ASSERT_EQ(q.u.size(), 3u);
  EXPECT_EQ(q.u[1], 0);
  EXPECT_EQ(q.u[2], 255);
  q.quantize(std::vector<float>{inf, 1.0f, -inf});
  EXPECT_EQ(q.u, (std::vector<uint8_t>{0, 0, 0}));
  EXPECT_EQ(q.zero, 0);
  EXPECT_TRUE(std::isfinite(q.scale));
}

// Every kernel this CPU can run (int8_kernels(); the best one is what the process starts on).
std::string kernels_tested() {
  std::string names;
  for (Int8Kernel k : int8_kernels())
    names += std::string(names.empty() ? "" : ", ") + int8_kernel_name(k);
  return names;
}

TEST(Int8Matrix, TheBestKernelTheCpuHasRunsUnlessTheEnvironmentNamesAnother) {
  const char* forced = std::getenv("MT_INT8_KERNEL");
  const auto all = int8_kernels();
  ASSERT_FALSE(all.empty());
  EXPECT_EQ(all.front(), Int8Kernel::kPortable);
  std::cout << "int8 kernels on this CPU: " << kernels_tested() << "; running "
            << int8_kernel_name(int8_kernel()) << "\n";
  if (forced == nullptr || *forced == '\0') {
    EXPECT_EQ(int8_kernel(), all.back());
  } else if (std::any_of(all.begin(), all.end(), [&](Int8Kernel k) {
               return std::string(int8_kernel_name(k)) == forced;
             })) {
    EXPECT_EQ(std::string(int8_kernel_name(int8_kernel())), forced);
  }
  // A kernel the CPU lacks is refused and changes nothing.
  const Int8Kernel now = int8_kernel();
  for (Int8Kernel k : {Int8Kernel::kPortable, Int8Kernel::kAvx2, Int8Kernel::kAvxVnni,
                       Int8Kernel::kAvx512Vnni, Int8Kernel::kDotprod, Int8Kernel::kI8mm})
    if (std::find(all.begin(), all.end(), k) == all.end()) {
      EXPECT_FALSE(use_int8_kernel(k)) << int8_kernel_name(k);
      EXPECT_EQ(int8_kernel(), now);
    }
}

TEST(Int8Matrix, QuantizedProductIsTheExactIntegerFormulaOnEveryKernel) {
  std::mt19937 rng(2);
  std::cout << "int8 kernels tested: " << kernels_tested() << "\n";
  for (int cols : {1, 5, 31, 32, 33, 63, 64, 65, 127, 128, 200, 512}) {
    for (int rows : {1, 3, 4, 7, 9}) {
      const Int8Matrix m = random_matrix(rows, cols, rng);
      QuantizedVector x;
      x.quantize(random_floats(static_cast<size_t>(cols), rng, -0.7f, 2.0f));
      const auto mul = random_floats(static_cast<size_t>(rows), rng);
      const auto add = random_floats(static_cast<size_t>(rows), rng);
      std::vector<float> want(static_cast<size_t>(rows));
      for (int r = 0; r < rows; ++r) {
        int64_t d = 0;
        for (int i = 0; i < cols; ++i)
          d += int64_t{m.q[static_cast<size_t>(r) * cols + i]} *
               (int64_t{x.u[static_cast<size_t>(i)]} - x.zero);
        const size_t k = static_cast<size_t>(r);
        want[k] = (m.bias[k] + m.scale[k] * x.scale * float(d)) * mul[k] + add[k];
      }
      for (const Int8Kernel k : int8_kernels()) {
        ASSERT_TRUE(use_int8_kernel(k));
        std::vector<float> got(static_cast<size_t>(rows));
        m.apply_quantized(x, got.data(), mul, add);
        for (int r = 0; r < rows; ++r)
          EXPECT_NEAR(got[static_cast<size_t>(r)], want[static_cast<size_t>(r)],
                      1e-5f * (1.0f + std::abs(want[static_cast<size_t>(r)])))
              << rows << " x " << cols << ", row " << r << ", " << int8_kernel_name(k);
      }
    }
  }
  use_best_int8_kernel();
}

TEST(Int8Matrix, TheQuantizedProductStaysWithinHalfAStepOfTheExactOne) {
  std::mt19937 rng(3);
  const Int8Matrix m = random_matrix(33, 300, rng);
  const auto x = random_floats(300, rng);
  const auto want = exact(m, x);
  std::vector<float> b(33);
  QuantizedVector xq;
  xq.quantize(x);
  m.apply_quantized(xq, b.data());
  for (size_t r = 0; r < want.size(); ++r) {
    // At most half a step of x per column.
    double bound = 0;
    for (int i = 0; i < m.cols; ++i) bound += std::abs(m.q[r * 300 + static_cast<size_t>(i)]);
    bound *= m.scale[r] * xq.scale * 0.5;
    EXPECT_NEAR(b[r], want[r], bound + 1e-5);
    EXPECT_GT(bound, 0.0);
  }
}

// A decoder of H=2, C=3 heads and classes, 4 vertices (V*3 = 12), encoder widths 8, 4, one
// LSTM layer of 4, written out in double as Decoder.forward (training/networks.py) computes it.
struct TinyDecoder {
  std::shared_ptr<DecoderWeights> w = std::make_shared<DecoderWeights>();
  std::vector<float> tcode;

  explicit TinyDecoder(std::mt19937& rng) {
    w->heads = 2;
    w->classes = 3;
    w->v3 = 12;
    w->slope = 0.2f;
    w->sizes = {12, 8, 4};
    w->bottleneck = random_matrix(4, 2 * 3 + 4, rng);
    w->lstm.push_back({random_matrix(16, 4, rng), random_matrix(16, 4, rng)});
    w->up = {random_matrix(8, 4, rng), random_matrix(12, 8, rng)};
    w->bias = random_floats(12, rng);
    w->expr_mean = random_floats(12, rng);
    w->expr_std = random_floats(12, rng, 0.5f, 2.0f);
    w->vertex_mean = random_floats(12, rng, -50.0f, 50.0f);
    w->vertex_std = random_floats(12, rng, 1.0f, 10.0f);
    tcode = random_floats(24, rng);
  }

  // One frame; h, c: the LSTM state, carried.
  std::vector<double> step(std::span<const int64_t> codes, std::vector<double>& h,
                           std::vector<double>& c) const {
    const DecoderWeights& d = *w;
    auto lrelu = [&](double v) { return v > 0 ? v : v * d.slope; };
    std::vector<float> in(10, 0.0f);
    for (int k = 0; k < 2; ++k) in[static_cast<size_t>(k * 3 + codes[k])] = 1.0f;
    for (int i = 0; i < 4; ++i) in[static_cast<size_t>(6 + i)] = tcode[static_cast<size_t>(20 + i)];
    std::vector<double> x = exact(d.bottleneck, in);
    for (double& v : x) v = lrelu(v);
    const std::vector<float> xf(x.begin(), x.end()), hf(h.begin(), h.end());
    const auto gi = exact(d.lstm[0].ih, xf), gh = exact(d.lstm[0].hh, hf);
    auto sig = [](double v) { return 1 / (1 + std::exp(-v)); };
    for (size_t k = 0; k < 4; ++k) {
      const double i = sig(gi[k] + gh[k]), f = sig(gi[4 + k] + gh[4 + k]);
      const double g = std::tanh(gi[8 + k] + gh[8 + k]), o = sig(gi[12 + k] + gh[12 + k]);
      c[k] = f * c[k] + i * g;
      h[k] = o * std::tanh(c[k]);
      x[k] += h[k];  // the residual connection
    }
    auto y = exact(d.up[0], std::vector<float>(x.begin(), x.end()));
    for (size_t k = 0; k < 8; ++k) y[k] = lrelu(y[k]) + tcode[12 + k];  // the first encoder skip
    const auto out = exact(d.up[1], std::vector<float>(y.begin(), y.end()));
    std::vector<double> mesh(12);
    for (size_t k = 0; k < 12; ++k)
      mesh[k] = tcode[k] * d.vertex_std[k] + d.vertex_mean[k] +
                (out[k] + d.bias[k]) * d.expr_std[k] + d.expr_mean[k];
    return mesh;
  }
};

TEST(NativeDecoder, StepsAsTheDecoderDoesCarryingItsStateUntilReset) {
  std::mt19937 rng(4);
  const TinyDecoder ref(rng);
  NativeDecoder sut(ref.w);
  EXPECT_FALSE(sut.set_template(std::vector<float>(23, 0.0f)));
  ASSERT_TRUE(sut.set_template(ref.tcode));
  const std::vector<std::vector<int64_t>> codes = {{0, 2}, {1, 1}, {2, 0}, {2, 2}};
  std::vector<double> h(4, 0.0), c(4, 0.0);
  std::vector<float> first;
  double worst = 0;
  for (int pass = 0; pass < 2; ++pass) {
    std::fill(h.begin(), h.end(), 0.0);
    std::fill(c.begin(), c.end(), 0.0);
    sut.reset();
    for (size_t t = 0; t < codes.size(); ++t) {
      const auto want = ref.step(codes[t], h, c);
      std::vector<float> got(12);
      sut.step(codes[t], got);
      for (size_t k = 0; k < 12; ++k) worst = std::max(worst, std::abs(got[k] - want[k]));
      if (t == 0 && pass == 0) first = got;
      if (t == 0 && pass == 1) {
        EXPECT_EQ(got, first);  // reset: a new utterance
      }
    }
  }
  // Every layer's input is quantized to 8 bits (as the int8 file's own layers do): a few
  // hundredths of a mm here, where a skip or a gate in the wrong place changes values by ~1.
  std::cout << "largest difference from the double-precision decoder: " << worst << " mm\n";
  EXPECT_LT(worst, 0.1);
}

// An audio encoder of 3 mel bands, 4 channels, a 2-tap first layer and 3-tap layers of
// dilations 1 and 2, a pool of 3, written out in double over the whole input (zeros before
// the start, as the zero state holds) as AudioEncoder.features and .codes compute it.
struct TinyAudio {
  std::shared_ptr<AudioWeights> w = std::make_shared<AudioWeights>();

  explicit TinyAudio(std::mt19937& rng) {
    w->n_mels = 3;
    w->channels = 4;
    w->pool = 3;
    w->window = 8;
    w->slope = 0.2f;
    w->first = {3, 2, 1, random_matrix(4, 6, rng)};
    w->convs = {{4, 3, 1, random_matrix(4, 12, rng)}, {4, 3, 2, random_matrix(4, 12, rng)}};
    w->out = random_matrix(5, 4, rng);
    w->mel_mean = random_floats(3, rng);
    w->mel_std = random_floats(3, rng, 0.5f, 2.0f);
  }

  // The code after each of mel's frames.
  std::vector<std::vector<double>> codes(const std::vector<std::vector<float>>& mel) const {
    const AudioWeights& a = *w;
    auto lrelu = [&](double v) { return v > 0 ? v : v * a.slope; };
    // conv over a whole sequence: input frame t - k·d for k < taps, zeros before 0.
    auto conv = [&](const AudioWeights::Conv& c, const std::vector<std::vector<double>>& in) {
      std::vector<std::vector<double>> out;
      for (size_t t = 0; t < in.size(); ++t) {
        std::vector<float> cols;
        for (int k = 0; k < c.taps; ++k) {
          const long src = long(t) - long(c.span()) + long(k * c.dilation);
          for (int i = 0; i < c.cin; ++i)
            cols.push_back(src < 0 ? 0.0f : float(in[size_t(src)][size_t(i)]));
        }
        out.push_back(exact(c.lin, cols));
      }
      return out;
    };
    std::vector<std::vector<double>> x;
    for (const auto& m : mel) {
      x.emplace_back();
      for (size_t i = 0; i < 3; ++i) x.back().push_back((m[i] - a.mel_mean[i]) / a.mel_std[i]);
    }
    auto h = conv(a.first, x);
    for (auto& f : h)
      for (double& v : f) v = lrelu(v);
    for (const auto& c : a.convs) {
      const auto y = conv(c, h);
      for (size_t t = 0; t < h.size(); ++t)
        for (size_t k = 0; k < 4; ++k) h[t][k] = 0.5 * (h[t][k] + lrelu(y[t][k]));
    }
    std::vector<std::vector<double>> codes;
    for (size_t t = 0; t < h.size(); ++t) {
      std::vector<float> mean(4, 0.0f);
      for (size_t p = 0; p < 3; ++p)
        if (t >= p)
          for (size_t k = 0; k < 4; ++k) mean[k] += float(h[t - p][k] / 3);
      codes.push_back(exact(a.out, mean));
    }
    return codes;
  }
};

TEST(NativeAudio, StreamsAsTheEncoderComputesTheWholeSequence) {
  std::mt19937 rng(5);
  const TinyAudio ref(rng);
  NativeAudio sut(ref.w);
  EXPECT_EQ(ref.w->state_sizes(), (std::vector<int>{3, 8, 16, 12}));
  std::vector<std::vector<float>> mel;
  for (int t = 0; t < 20; ++t) mel.push_back(random_floats(3, rng, -3.0f, 3.0f));
  const auto want = ref.codes(mel);
  std::vector<float> state(static_cast<size_t>(ref.w->state_size()), 0.0f), code(5);
  double worst = 0;
  for (size_t t = 0; t < mel.size(); ++t) {
    sut.step(mel[t], state, code);
    for (size_t k = 0; k < 5; ++k) worst = std::max(worst, std::abs(code[k] - want[t][k]));
  }
  // Every layer's input is quantized to 8 bits (as the int8 file's own Linears do): a few
  // hundredths here, where a tap in the wrong place changes codes by ~1.
  std::cout << "largest difference from the double-precision encoder: " << worst << "\n";
  EXPECT_LT(worst, 0.05);
  // Without a code to write, the state advances the same way.
  std::vector<float> again(state.size(), 0.0f);
  for (const auto& m : mel) sut.step(m, again, {});
  EXPECT_EQ(again, state);
  // The initial state is `frames` steps of silence from zeros.
  const std::vector<float> silence(3, -4.0f);
  std::vector<float> s(state.size(), 0.0f);
  for (int i = 0; i < 8; ++i) sut.step(silence, s, {});
  EXPECT_EQ(sut.initial_state(silence, 8), s);
}

TEST(Int8Matrix, AColumnsViewIsTheProductOverThoseColumns) {
  std::mt19937 rng(6);
  const Int8Matrix m = random_matrix(9, 200, rng);
  const Int8Matrix v = m.columns(37, 100, false);
  EXPECT_EQ(v.ld, 200);
  QuantizedVector x;
  x.quantize(random_floats(100, rng));
  for (const Int8Kernel k : int8_kernels()) {
    ASSERT_TRUE(use_int8_kernel(k));
    std::vector<float> got(9);
    v.apply_quantized(x, got.data());
    for (size_t r = 0; r < 9; ++r) {
      int64_t d = 0;
      for (size_t i = 0; i < 100; ++i)
        d += int64_t{m.q[r * 200 + 37 + i]} * (int64_t{x.u[i]} - x.zero);
      EXPECT_NEAR(got[r], m.scale[r] * x.scale * float(d), 1e-4f * (1 + std::abs(got[r])))
          << int8_kernel_name(k);
    }
  }
  use_best_int8_kernel();
}

// The context step's past taps with and without the embedding tables: the same bases up to
// rounding, frame after frame (the tables read the codes the step drew before).
TEST(ContextHeads, EmbeddingTablesGiveTheSameBasesAsTheProducts) {
  std::mt19937 rng(7);
  const int L = 2, H = 3, D = 4, C = 5, A = 6, hd = H * D;
  auto w = std::make_shared<ContextWeights>();
  w->layers = L;
  w->heads = H;
  w->hidden = D;
  w->classes = C;
  w->audio = A;
  w->slope = 0.2f;
  w->history = 2;
  static const std::vector<float> emb = random_floats(size_t(H * C * D), rng);
  w->embedding = emb.data();
  for (int l = 0; l < L; ++l)
    for (int h = 0; h < H; ++h) w->cur_q.push_back(random_matrix(D, (h + 1) * D, rng));
  for (int h = 0; h < H; ++h) w->out_q.push_back(random_matrix(C, D, rng));
  for (int l = 0; l < L; ++l) {
    ContextWeights::Tap t;
    t.dilation = l + 1;
    t.first = l == 0;
    t.past = random_matrix(hd, (t.first ? 1 : 2) * hd, rng);
    t.audio = random_matrix(hd, A, rng);
    w->taps.push_back(std::move(t));
  }
  w->out_audio = random_matrix(H * C, A, rng);
  auto tabled = std::make_shared<ContextWeights>(*w);
  tabled->use_tables = true;
  for (auto& t : tabled->taps) {
    if (!t.first) t.past_x = t.past.columns(0, hd, true);
    t.table = embedding_table(t.past, t.first ? 0 : hd, emb.data(), H, C, D);
  }
  ContextHeads plain(w), sut(tabled);
  const size_t frame = size_t(L) * hd;
  std::vector<float> hist_a(frame * 2, 0.0f), hist_b(frame * 2, 0.0f);
  std::vector<float> ba(frame), bb(frame), oa(size_t(H * C)), ob(size_t(H * C)), lg(size_t(H * C)),
      now(frame), gumbel(size_t(H * C), 0.0f);
  std::vector<int64_t> ca(H), cb(H);
  auto advance = [&](std::vector<float>& hist) {  // as native_context_step shifts it
    for (int l = 0; l < L; ++l) {
      float* layer = hist.data() + size_t(l) * 2 * hd;
      std::copy(layer + hd, layer + 2 * hd, layer);
      std::copy(now.begin() + l * hd, now.begin() + (l + 1) * hd, layer + hd);
    }
  };
  double worst = 0, largest = 0;
  for (int t = 0; t < 8; ++t) {
    const auto audio = random_floats(size_t(A), rng);
    plain.bases(audio, hist_a, ba, oa);
    sut.bases(audio, hist_b, bb, ob);
    for (size_t k = 0; k < frame; ++k) {
      worst = std::max(worst, double(std::abs(ba[k] - bb[k])));
      largest = std::max(largest, double(std::abs(ba[k])));
    }
    EXPECT_EQ(oa, ob);
    // Both continue from the plain bases, so that their codes and histories stay equal.
    plain.step(ba, oa, gumbel, ca, lg, now);
    advance(hist_a);
    sut.step(ba, oa, gumbel, cb, lg, now);
    advance(hist_b);
    EXPECT_EQ(ca, cb) << "frame " << t;
  }
  // 8-bit rounding of different inputs (the embeddings quantized, or the table rows): about
  // 1 % of the values here; a table row of the wrong head or frame would be ~50 %.
  std::cout << "largest difference of the bases with tables: " << worst << " (largest value "
            << largest << ")\n";
  EXPECT_LT(worst, 0.05 * largest);
  EXPECT_GT(worst, 0.0);  // the tables were used (they round differently)
  // After a reset the tables see no code before the sequence, as the zero history holds.
  sut.reset();
  std::fill(hist_b.begin(), hist_b.end(), 0.0f);
  plain.reset();
  std::fill(hist_a.begin(), hist_a.end(), 0.0f);
  const auto audio = random_floats(size_t(A), rng);
  plain.bases(audio, hist_a, ba, oa);
  sut.bases(audio, hist_b, bb, ob);
  for (size_t k = 0; k < frame; ++k) EXPECT_NEAR(ba[k], bb[k], 0.05 * largest);
}

}  // namespace
}  // namespace mt::inference
