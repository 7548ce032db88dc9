#include "context_heads.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace mt::inference {
namespace {

// The hot loops: most of the step's time. Sixteen partial sums, which the compiler turns into
// vector registers; on x86 a copy for AVX-512 and AVX2 is picked at load (ifunc), as the
// release build targets plain x86-64.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define MT_VECTOR_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define MT_VECTOR_CLONES
#endif

MT_VECTOR_CLONES float dot(const float* a, const float* b, int n) {
  float acc[16] = {};
  int i = 0;
  for (; i + 16 <= n; i += 16)
    for (int k = 0; k < 16; ++k) acc[k] += a[i + k] * b[i + k];
  float s = 0.0f;
  for (; i < n; ++i) s += a[i] * b[i];
  for (int k = 0; k < 16; ++k) s += acc[k];
  return s;
}

// y[r] = b[r] + W[r, :n] · x for r < rows; W rows `stride` apart.
void affine(const float* w, int stride, const float* b, const float* x, int n, int rows, float* y) {
  for (int r = 0; r < rows; ++r) y[r] = b[r] + dot(w + static_cast<size_t>(r) * stride, x, n);
}

// y[k] += s · q[k] for k < n.
MT_VECTOR_CLONES void add_scaled(const int8_t* q, float s, int n, float* y) {
  for (int k = 0; k < n; ++k) y[k] += s * static_cast<float>(q[k]);
}

}  // namespace

Int8Matrix embedding_table(const Int8Matrix& past, int first_col, const float* embedding,
                           int heads, int classes, int hidden) {
  const int n = past.rows;
  // Row h·C + c, one output k at a time: past's weights on head h's embedding, dequantized,
  // times that class's embedding.
  std::vector<float> block(static_cast<size_t>(hidden));
  return Int8Matrix::quantize_rows(heads * classes, n, [&](int row, float* out) {
    const int h = row / classes;
    const float* e = embedding + static_cast<size_t>(row) * hidden;
    for (int k = 0; k < n; ++k) {
      const int8_t* w = past.q + static_cast<size_t>(k) * past.ld + first_col + h * hidden;
      for (int i = 0; i < hidden; ++i)
        block[static_cast<size_t>(i)] = static_cast<float>(w[i]);
      out[k] = past.scale[static_cast<size_t>(k)] * dot(block.data(), e, hidden);
    }
  });
}

void push_history(std::vector<float>& history, std::span<const float> now, int layers, size_t row) {
  const size_t frames = history.size() / (row * static_cast<size_t>(layers));
  for (size_t l = 0; l < static_cast<size_t>(layers); ++l) {
    float* layer = history.data() + l * frames * row;
    std::memmove(layer, layer + row, sizeof(float) * row * (frames - 1));
    std::memcpy(layer + row * (frames - 1), now.data() + l * row, sizeof(float) * row);
  }
}

void prepare_tables(ContextWeights& w) {
  // The past taps' parts on the code embeddings as tables, when they take at most 32 MB
  // (H=16, C=128: 8 MB, and 4 MB fewer weights read per frame; H=64 would need 134 MB and
  // keeps the products).
  const int64_t hd = int64_t{w.heads} * w.hidden;
  const int64_t table_bytes = int64_t{w.layers} * w.heads * w.classes * hd;
  w.use_tables = table_bytes <= (int64_t{32} << 20);
  if (!w.use_tables) return;
  for (ContextWeights::Tap& tap : w.taps) {
    const int first_col = tap.first ? 0 : static_cast<int>(hd);
    if (!tap.first) tap.past_x = tap.past.columns(0, static_cast<int>(hd), true);
    tap.table = embedding_table(tap.past, first_col, w.embedding, w.heads, w.classes, w.hidden);
  }
}

ContextHeads::ContextHeads(std::shared_ptr<const ContextWeights> w)
    : w_(std::move(w)),
      past_codes_(static_cast<size_t>(w_->history) * w_->heads, -1),
      e_(static_cast<size_t>(w_->heads + 1) * w_->hidden),
      xs_(static_cast<size_t>(w_->layers + 1) * w_->heads * w_->hidden),
      pin_(2 * static_cast<size_t>(w_->heads) * w_->hidden),
      tmp_(static_cast<size_t>(w_->heads) * w_->hidden) {}

void ContextHeads::reset() { std::fill(past_codes_.begin(), past_codes_.end(), -1); }

void ContextHeads::bases(std::span<const float> audio, std::span<const float> history,
                         std::span<float> bases, std::span<float> oa) {
  const ContextWeights& w = *w_;
  const size_t hd = static_cast<size_t>(w.heads) * w.hidden;
  const auto frame = [&](int layer, int back) {  // layer's input `back` frames ago
    return history.data() +
           (static_cast<size_t>(layer) * w.history + static_cast<size_t>(w.history - back)) * hd;
  };
  // The large products here take their inputs quantized to 8 bits (as the file's own
  // dynamically quantized Linears do), for the CPU's integer dot-product instructions.
  qaudio_.quantize(audio);
  for (int l = 0; l < w.layers; ++l) {
    const ContextWeights::Tap& tap = w.taps[static_cast<size_t>(l)];
    float* out = bases.data() + static_cast<size_t>(l) * hd;
    tap.audio.apply_quantized(qaudio_, tmp_.data());
    if (w.use_tables) {
      // The layer's own input at t - d, then one table row per head for its code there.
      if (tap.first) {
        for (size_t k = 0; k < hd; ++k) out[k] = tmp_[k] + tap.past.bias[k];
      } else {
        qpin_.quantize({frame(l, tap.dilation), hd});
        tap.past_x.apply_quantized(qpin_, out, {}, tmp_);
      }
      const int64_t* codes =
          past_codes_.data() + static_cast<size_t>(w.history - tap.dilation) * w.heads;
      for (int h = 0; h < w.heads; ++h) {
        if (codes[h] < 0) continue;  // before the sequence: a zero embedding
        const size_t row = static_cast<size_t>(h) * w.classes + static_cast<size_t>(codes[h]);
        add_scaled(tap.table.q + row * static_cast<size_t>(tap.table.ld), tap.table.scale[row],
                   static_cast<int>(hd), out);
      }
      continue;
    }
    const float* embedded = frame(0, tap.dilation);
    if (tap.first) {
      qpin_.quantize({embedded, hd});
    } else {
      std::memcpy(pin_.data(), frame(l, tap.dilation), sizeof(float) * hd);
      std::memcpy(pin_.data() + hd, embedded, sizeof(float) * hd);
      qpin_.quantize(pin_);
    }
    tap.past.apply_quantized(qpin_, out, {}, tmp_);
  }
  w.out_audio.apply_quantized(qaudio_, oa.data());
}

void ContextHeads::step(std::span<const float> bases, std::span<const float> oa,
                        std::span<const float> gumbel, std::span<int64_t> codes,
                        std::span<float> logits, std::span<float> now) {
  const ContextWeights& w = *w_;
  const int L = w.layers, H = w.heads, D = w.hidden, C = w.classes;
  const size_t hd = static_cast<size_t>(H) * D;
  const bool int8 = w.int8();
  std::fill(e_.begin(), e_.end(), 0.0f);
  std::fill(xs_.begin(), xs_.end(), 0.0f);
  float y[1024];  // D ≤ 1024 (checked at load)
  for (int h = 0; h < H; ++h) {
    const int n = (h + 1) * D;
    const float* x = nullptr;
    for (int l = 0; l < L; ++l) {
      // Layer 0 sees the embeddings of heads < h (row 0 of e_ is the zero "head -1"); later
      // layers their input for heads <= h, head h's computed just now by the layer before.
      const float* cin = l == 0 ? e_.data() : xs_.data() + static_cast<size_t>(l) * hd;
      const size_t head = static_cast<size_t>(l) * H + static_cast<size_t>(h);
      if (int8) {
        qpin_.quantize({cin, static_cast<size_t>(n)});
        w.cur_q[head].apply_quantized(qpin_, y);
      } else
        affine(w.cur_w + head * D * hd, static_cast<int>(hd), w.cur_b + head * D, cin, n, D, y);
      const float* base = bases.data() + head * D;
      float* out = xs_.data() + static_cast<size_t>(l + 1) * hd + static_cast<size_t>(h) * D;
      const float* res = xs_.data() + static_cast<size_t>(l) * hd + static_cast<size_t>(h) * D;
      for (int k = 0; k < D; ++k) {
        float v = base[k] + y[k];
        v = v > 0.0f ? v : v * w.slope;
        out[k] = l == 0 ? v : res[k] + v;
      }
      x = out;
    }
    float* lg = logits.data() + static_cast<size_t>(h) * C;
    if (int8) {
      qpin_.quantize({x, static_cast<size_t>(D)});
      w.out_q[static_cast<size_t>(h)].apply_quantized(qpin_, lg);
    } else
      affine(w.out_w + static_cast<size_t>(h) * C * D, D, w.out_b + static_cast<size_t>(h) * C, x,
             D, C, lg);
    const float* a = oa.data() + static_cast<size_t>(h) * C;
    const float* g = gumbel.data() + static_cast<size_t>(h) * C;
    int best = 0;
    float best_v = 0.0f;
    for (int c = 0; c < C; ++c) {
      lg[c] += a[c];
      const float v = lg[c] + g[c];
      if (c == 0 || v > best_v) {  // the first of equal maxima, as torch.argmax
        best = c;
        best_v = v;
      }
    }
    codes[static_cast<size_t>(h)] = best;
    std::memcpy(e_.data() + static_cast<size_t>(h + 1) * D,
                w.embedding + (static_cast<size_t>(h) * C + static_cast<size_t>(best)) * D,
                sizeof(float) * static_cast<size_t>(D));
  }
  // This frame's codes join those the tables look up.
  if (!past_codes_.empty()) {
    std::copy(past_codes_.begin() + H, past_codes_.end(), past_codes_.begin());
    std::copy(codes.begin(), codes.begin() + H, past_codes_.end() - H);
  }
  // The frame's layer inputs: layer 0 the embeddings (e_ without its zero row), layer l > 0
  // the output of layer l - 1.
  std::memcpy(now.data(), e_.data() + D, sizeof(float) * hd);
  for (int l = 1; l < L; ++l)
    std::memcpy(now.data() + static_cast<size_t>(l) * hd, xs_.data() + static_cast<size_t>(l) * hd,
                sizeof(float) * hd);
}

}  // namespace mt::inference
