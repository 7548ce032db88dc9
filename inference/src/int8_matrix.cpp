#include "int8_matrix.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

namespace mt::inference {
namespace {

// On x86 a copy for AVX-512 and AVX2 is picked at load (ifunc), as the release build targets
// plain x86-64.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define MT_VECTOR_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#define MT_HAVE_VNNI 1
#else
#define MT_VECTOR_CLONES
#define MT_HAVE_VNNI 0
#endif

// out[r] = Σ_i q[r, i] · u[i] (int32) for i < cols, rows `ld` apart, the portable way: 16-bit
// products, which the vectoriser turns into multiply-add instructions.
MT_VECTOR_CLONES void gemv_u8s8_plain(const int8_t* q, int rows, int cols, int ld,
                                      const uint8_t* u, int32_t* out) {
  for (int r = 0; r < rows; ++r) {
    const int8_t* row = q + static_cast<size_t>(r) * ld;
    int32_t s = 0;
    for (int i = 0; i < cols; ++i) s += static_cast<int16_t>(row[i]) * static_cast<int16_t>(u[i]);
    out[r] = s;
  }
}

#if MT_HAVE_VNNI
// GCC 12's AVX-512 headers trip -Wmaybe-uninitialized in their own reduce and masked-load
// helpers (an "undefined" vector they start from).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
// The same with AVX-512 VNNI: vpdpbusd multiplies 64 unsigned by 64 signed bytes and adds them
// in 16 int32 lanes; four rows share each load of u.
__attribute__((target("avx512f,avx512bw,avx512vnni"))) void gemv_u8s8_vnni(
    const int8_t* q, int rows, int cols, int ld, const uint8_t* u, int32_t* out) {
  const int full = cols / 64 * 64;
  const __mmask64 tail = cols == full ? 0 : (~__mmask64{0} >> (64 - (cols - full)));
  int r = 0;
  for (; r + 4 <= rows; r += 4) {
    const int8_t* p = q + static_cast<size_t>(r) * ld;
    __m512i a0 = _mm512_setzero_si512(), a1 = a0, a2 = a0, a3 = a0;
    for (int i = 0; i < full; i += 64) {
      const __m512i x = _mm512_loadu_si512(u + i);
      a0 = _mm512_dpbusd_epi32(a0, x, _mm512_loadu_si512(p + i));
      a1 = _mm512_dpbusd_epi32(a1, x, _mm512_loadu_si512(p + ld + i));
      a2 = _mm512_dpbusd_epi32(a2, x, _mm512_loadu_si512(p + 2 * ld + i));
      a3 = _mm512_dpbusd_epi32(a3, x, _mm512_loadu_si512(p + 3 * ld + i));
    }
    if (tail) {
      const __m512i x = _mm512_maskz_loadu_epi8(tail, u + full);
      a0 = _mm512_dpbusd_epi32(a0, x, _mm512_maskz_loadu_epi8(tail, p + full));
      a1 = _mm512_dpbusd_epi32(a1, x, _mm512_maskz_loadu_epi8(tail, p + ld + full));
      a2 = _mm512_dpbusd_epi32(a2, x, _mm512_maskz_loadu_epi8(tail, p + 2 * ld + full));
      a3 = _mm512_dpbusd_epi32(a3, x, _mm512_maskz_loadu_epi8(tail, p + 3 * ld + full));
    }
    // The four sums at once (a transposing reduction, ~10 instructions instead of 4 × 8):
    // pairs of rows interleaved and added, then pairs of pairs, then the four 128-bit lanes.
    const __m512i p01 = _mm512_add_epi32(_mm512_unpacklo_epi32(a0, a1), _mm512_unpackhi_epi32(a0, a1));
    const __m512i p23 = _mm512_add_epi32(_mm512_unpacklo_epi32(a2, a3), _mm512_unpackhi_epi32(a2, a3));
    const __m512i quad = _mm512_add_epi32(_mm512_unpacklo_epi64(p01, p23), _mm512_unpackhi_epi64(p01, p23));
    const __m256i h = _mm256_add_epi32(_mm512_castsi512_si256(quad), _mm512_extracti64x4_epi64(quad, 1));
    const __m128i four = _mm_add_epi32(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + r), four);
  }
  for (; r < rows; ++r) {
    const int8_t* p = q + static_cast<size_t>(r) * ld;
    __m512i a = _mm512_setzero_si512();
    for (int i = 0; i < full; i += 64)
      a = _mm512_dpbusd_epi32(a, _mm512_loadu_si512(u + i), _mm512_loadu_si512(p + i));
    if (tail)
      a = _mm512_dpbusd_epi32(a, _mm512_maskz_loadu_epi8(tail, u + full),
                              _mm512_maskz_loadu_epi8(tail, p + full));
    out[r] = _mm512_reduce_add_epi32(a);
  }
}
#pragma GCC diagnostic pop
#endif

bool cpu_has_vnni() {
#if MT_HAVE_VNNI
  return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
         __builtin_cpu_supports("avx512vnni");
#else
  return false;
#endif
}

std::atomic<bool> g_vnni{cpu_has_vnni()};

void gemv_u8s8(const int8_t* q, int rows, int cols, int ld, const uint8_t* u, int32_t* out) {
#if MT_HAVE_VNNI
  if (g_vnni.load(std::memory_order_relaxed)) return gemv_u8s8_vnni(q, rows, cols, ld, u, out);
#endif
  gemv_u8s8_plain(q, rows, cols, ld, u, out);
}

// lo = min(lo, x), hi = max(hi, x).
MT_VECTOR_CLONES void min_max(const float* x, size_t n, float& lo, float& hi) {
  float l = lo, h = hi;
  for (size_t i = 0; i < n; ++i) {
    l = std::min(l, x[i]);
    h = std::max(h, x[i]);
  }
  lo = l;
  hi = h;
}

// u = round(x · inv + zero) within [0, 255]: + 0.5 and truncation (no nearbyint, a library
// call per value that took 6 % of a frame). A NaN (from a damaged model's weights) becomes 0:
// converting it would be undefined.
MT_VECTOR_CLONES void to_u8(const float* x, size_t n, float inv, float zero, uint8_t* u) {
  const float z = zero + 0.5f;
  for (size_t i = 0; i < n; ++i) {
    const float v = x[i] * inv + z;
    u[i] = v >= 0.0f ? static_cast<uint8_t>(v <= 255.0f ? v : 255.0f) : uint8_t{0};
  }
}

std::vector<int32_t> row_sums(const int8_t* q, int rows, int cols, int ld) {
  std::vector<int32_t> s(static_cast<size_t>(rows), 0);
  for (int r = 0; r < rows; ++r)
    for (int i = 0; i < cols; ++i) s[static_cast<size_t>(r)] += q[static_cast<size_t>(r) * ld + i];
  return s;
}

}  // namespace

bool int8_dot_instructions() { return g_vnni.load(); }

bool use_int8_dot_instructions(bool on) {
  g_vnni.store(on && cpu_has_vnni());
  return g_vnni.load();
}

void QuantizedVector::quantize(std::span<const float> x) {
  float lo = 0.0f, hi = 0.0f;
  min_max(x.data(), x.size(), lo, hi);
  if (!std::isfinite(hi - lo)) {  // infinite values (a damaged model's): zeros, no UB
    scale = 1.0f;
    zero = 0;
    u.assign(x.size(), 0);
    return;
  }
  scale = hi > lo ? (hi - lo) / 255.0f : 1.0f;
  zero = static_cast<int>(std::clamp(std::nearbyint(-lo / scale), 0.0f, 255.0f));
  u.resize(x.size());
  to_u8(x.data(), x.size(), 1.0f / scale, static_cast<float>(zero), u.data());
}

Int8Matrix Int8Matrix::quantize_rows(int rows, int cols,
                                     const std::function<void(int, float*)>& row_of) {
  auto values = std::make_shared<std::vector<int8_t>>();
  values->reserve(static_cast<size_t>(rows) * cols);
  Int8Matrix m;
  m.rows = rows;
  m.cols = cols;
  std::vector<float> row(static_cast<size_t>(cols));
  for (int r = 0; r < rows; ++r) {
    row_of(r, row.data());
    float top = 0.0f;
    for (float v : row) top = std::max(top, std::abs(v));
    const float s = top > 0.0f ? top / 127.0f : 1.0f;
    for (float v : row)
      values->push_back(static_cast<int8_t>(std::lround(std::clamp(v / s, -127.0f, 127.0f))));
    m.scale.push_back(s);
  }
  m.q = values->data();
  m.storage = std::move(values);
  m.bias.assign(static_cast<size_t>(rows), 0.0f);
  m.ld = cols;
  m.sums = row_sums(m.q, rows, cols, cols);
  return m;
}

Int8Matrix Int8Matrix::quantize(const float* w, int stride, int rows, int cols, const float* bias) {
  Int8Matrix m = quantize_rows(rows, cols, [&](int r, float* row) {
    std::copy_n(w + static_cast<size_t>(r) * stride, cols, row);
  });
  if (bias) m.bias.assign(bias, bias + rows);
  return m;
}

Int8Matrix Int8Matrix::from_qint8(const int8_t* q, float scale, int rows, int cols,
                                  const float* bias, std::shared_ptr<const void> owner) {
  Int8Matrix m;
  m.rows = rows;
  m.cols = cols;
  if (owner) {
    m.q = q;
    m.storage = std::move(owner);
  } else {
    auto values = std::make_shared<std::vector<int8_t>>(q, q + static_cast<size_t>(rows) * cols);
    m.q = values->data();
    m.storage = std::move(values);
  }
  m.scale.assign(static_cast<size_t>(rows), scale);
  m.bias = bias ? std::vector<float>(bias, bias + rows) : std::vector<float>(rows, 0.0f);
  m.ld = cols;
  m.sums = row_sums(m.q, rows, cols, cols);
  return m;
}

Int8Matrix Int8Matrix::columns(int first, int count, bool with_bias) const {
  Int8Matrix m;
  m.rows = rows;
  m.cols = count;
  m.ld = ld;
  m.q = q + first;
  m.storage = storage;
  m.scale = scale;
  m.bias = with_bias ? bias : std::vector<float>(static_cast<size_t>(rows), 0.0f);
  m.sums = row_sums(m.q, rows, count, ld);
  return m;
}

void Int8Matrix::apply_quantized(const QuantizedVector& x, float* y, std::span<const float> mul,
                                 std::span<const float> add) const {
  thread_local std::vector<int32_t> dots;  // grows to the largest matrix once per thread
  dots.resize(static_cast<size_t>(rows));
  gemv_u8s8(q, rows, cols, ld, x.u.data(), dots.data());
  for (int r = 0; r < rows; ++r) {
    const size_t i = static_cast<size_t>(r);
    const int32_t d = dots[i] - x.zero * sums[i];
    float v = bias[i] + scale[i] * x.scale * static_cast<float>(d);
    if (!mul.empty()) v *= mul[i];
    if (!add.empty()) v += add[i];
    y[i] = v;
  }
}

}  // namespace mt::inference
