#include "int8_matrix.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif
#if defined(__aarch64__)
#include <arm_neon.h>
#include <asm/hwcap.h>
#include <sys/auxv.h>
#endif

namespace mt::inference {
namespace {

// The matrix-vector kernels, one per instruction set (Int8Kernel, int8_matrix.h); each gives
// exactly out[r] = Σ_i q[r, i] · u[i] (int32) for i < cols, rows `ld` apart.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define MT_X86_KERNELS 1
#else
#define MT_X86_KERNELS 0
#endif

// The portable loop: 16-bit products, which the vectoriser turns into widening multiply-adds
// (SSE2's pmaddwd on plain x86-64, NEON's smlal on arm64).
#define MT_GEMV_WIDENING_BODY                                                                      \
  for (int r = 0; r < rows; ++r) {                                                                 \
    const int8_t* row = q + static_cast<size_t>(r) * ld;                                           \
    int32_t s = 0;                                                                                 \
    for (int i = 0; i < cols; ++i) s += static_cast<int16_t>(row[i]) * static_cast<int16_t>(u[i]); \
    out[r] = s;                                                                                    \
  }

// Σ_{from ≤ i < to} p[i] · (u[i] − shift): the vector kernels' tails.
int32_t dot_tail(const int8_t* p, const uint8_t* u, int from, int to, int32_t shift = 0) {
  int32_t s = 0;
  for (int i = from; i < to; ++i) s += int32_t{p[i]} * (int32_t{u[i]} - shift);
  return s;
}

void gemv_portable(const int8_t* q, int rows, int cols, int ld, const uint8_t* u, int32_t* out) {
  MT_GEMV_WIDENING_BODY
}

#if MT_X86_KERNELS
// The same loop for AVX2: 256-bit vpmaddwd, 16 multiply-adds per instruction.
__attribute__((target("avx2"))) void gemv_avx2(const int8_t* q, int rows, int cols, int ld,
                                               const uint8_t* u, int32_t* out) {
  MT_GEMV_WIDENING_BODY
}

// AVX-VNNI (VEX, 256-bit): vpdpbusd multiplies 32 unsigned by 32 signed bytes and adds them in
// 8 int32 lanes; four rows share each load of u; the tail (< 32 columns) is summed plainly.
__attribute__((target("avx2,avxvnni"))) void gemv_avx_vnni(const int8_t* q, int rows, int cols,
                                                           int ld, const uint8_t* u, int32_t* out) {
  const int full = cols / 32 * 32;
  auto tail = [&](const int8_t* p) { return dot_tail(p, u, full, cols); };
  int r = 0;
  for (; r + 4 <= rows; r += 4) {
    const int8_t* p = q + static_cast<size_t>(r) * ld;
    __m256i a0 = _mm256_setzero_si256(), a1 = a0, a2 = a0, a3 = a0;
    for (int i = 0; i < full; i += 32) {
      // (No lambda for the loads: a lambda does not inherit the function's target.)
      const __m256i x = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(u + i));
      const __m256i* w = reinterpret_cast<const __m256i*>(p + i);
      a0 = _mm256_dpbusd_avx_epi32(a0, x, _mm256_loadu_si256(w));
      a1 = _mm256_dpbusd_avx_epi32(
          a1, x, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p + ld + i)));
      a2 = _mm256_dpbusd_avx_epi32(
          a2, x, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p + 2 * ld + i)));
      a3 = _mm256_dpbusd_avx_epi32(
          a3, x, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p + 3 * ld + i)));
    }
    // The four sums at once: horizontal adds of pairs, then of pairs of pairs, then the halves.
    const __m256i h = _mm256_hadd_epi32(_mm256_hadd_epi32(a0, a1), _mm256_hadd_epi32(a2, a3));
    __m128i four = _mm_add_epi32(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
    if (full < cols)
      four = _mm_add_epi32(
          four, _mm_setr_epi32(tail(p), tail(p + ld), tail(p + 2 * ld), tail(p + 3 * ld)));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + r), four);
  }
  for (; r < rows; ++r) {
    const int8_t* p = q + static_cast<size_t>(r) * ld;
    __m256i a = _mm256_setzero_si256();
    for (int i = 0; i < full; i += 32)
      a = _mm256_dpbusd_avx_epi32(a, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(u + i)),
                                  _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p + i)));
    const __m128i h = _mm_add_epi32(_mm256_castsi256_si128(a), _mm256_extracti128_si256(a, 1));
    const __m128i h2 = _mm_hadd_epi32(h, h);
    out[r] = _mm_cvtsi128_si32(_mm_hadd_epi32(h2, h2)) + tail(p);
  }
}

// GCC 12's AVX-512 headers trip -Wmaybe-uninitialized in their own reduce and masked-load
// helpers (an "undefined" vector they start from).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
// AVX-512 VNNI: vpdpbusd on 64 unsigned by 64 signed bytes in 16 int32 lanes; four rows share
// each load of u; the tail is a masked load.
__attribute__((target("avx512f,avx512bw,avx512vnni"))) void gemv_avx512_vnni(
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
    const __m512i p01 =
        _mm512_add_epi32(_mm512_unpacklo_epi32(a0, a1), _mm512_unpackhi_epi32(a0, a1));
    const __m512i p23 =
        _mm512_add_epi32(_mm512_unpacklo_epi32(a2, a3), _mm512_unpackhi_epi32(a2, a3));
    const __m512i quad =
        _mm512_add_epi32(_mm512_unpacklo_epi64(p01, p23), _mm512_unpackhi_epi64(p01, p23));
    const __m256i h =
        _mm256_add_epi32(_mm512_castsi512_si256(quad), _mm512_extracti64x4_epi64(quad, 1));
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
#endif  // MT_X86_KERNELS

#if defined(__aarch64__) && defined(__GNUC__) && !defined(__clang__)
#define MT_ARM64_KERNELS 1
#else
#define MT_ARM64_KERNELS 0
#endif

#if MT_ARM64_KERNELS
// The dot-product extension (ARMv8.2 asimddp: Cortex-A76/A77/A78, the Quest 2/3 class): sdot
// multiplies 16 signed by 16 signed bytes into 4 int32 lanes. u is unsigned, so it goes in
// shifted by 128 (an exclusive or of the sign bit) and 128 · Σ q (the row's sum, which the
// matrix keeps) is added back: Σ q·u = Σ q·(u − 128) + 128 · Σ q. Four rows share each load.
__attribute__((target("arch=armv8.2-a+dotprod"))) void gemv_dotprod(const int8_t* q, int rows,
                                                                    int cols, int ld,
                                                                    const uint8_t* u,
                                                                    const int32_t* sums,
                                                                    int32_t* out) {
  const int full = cols / 16 * 16;
  const uint8x16_t sign = vdupq_n_u8(0x80);
  auto tail = [&](const int8_t* p) { return dot_tail(p, u, full, cols, 128); };
  int r = 0;
  for (; r + 4 <= rows; r += 4) {
    const int8_t* p = q + static_cast<size_t>(r) * ld;
    int32x4_t a0 = vdupq_n_s32(0), a1 = a0, a2 = a0, a3 = a0;
    for (int i = 0; i < full; i += 16) {
      const int8x16_t x = vreinterpretq_s8_u8(veorq_u8(vld1q_u8(u + i), sign));
      a0 = vdotq_s32(a0, vld1q_s8(p + i), x);
      a1 = vdotq_s32(a1, vld1q_s8(p + ld + i), x);
      a2 = vdotq_s32(a2, vld1q_s8(p + 2 * ld + i), x);
      a3 = vdotq_s32(a3, vld1q_s8(p + 3 * ld + i), x);
    }
    out[r] = vaddvq_s32(a0) + tail(p) + 128 * sums[r];
    out[r + 1] = vaddvq_s32(a1) + tail(p + ld) + 128 * sums[r + 1];
    out[r + 2] = vaddvq_s32(a2) + tail(p + 2 * ld) + 128 * sums[r + 2];
    out[r + 3] = vaddvq_s32(a3) + tail(p + 3 * ld) + 128 * sums[r + 3];
  }
  for (; r < rows; ++r) {
    const int8_t* p = q + static_cast<size_t>(r) * ld;
    int32x4_t a = vdupq_n_s32(0);
    for (int i = 0; i < full; i += 16)
      a = vdotq_s32(a, vld1q_s8(p + i), vreinterpretq_s8_u8(veorq_u8(vld1q_u8(u + i), sign)));
    out[r] = vaddvq_s32(a) + tail(p) + 128 * sums[r];
  }
}

// The 8-bit matrix-multiply extension (ARMv8.6 i8mm: Cortex-A510/A710/X2 and later): usdot
// multiplies 16 unsigned by 16 signed bytes, so u goes in as it is. Four rows share each load.
__attribute__((target("arch=armv8.6-a+i8mm"))) void gemv_i8mm(const int8_t* q, int rows, int cols,
                                                              int ld, const uint8_t* u,
                                                              int32_t* out) {
  const int full = cols / 16 * 16;
  auto tail = [&](const int8_t* p) { return dot_tail(p, u, full, cols); };
  int r = 0;
  for (; r + 4 <= rows; r += 4) {
    const int8_t* p = q + static_cast<size_t>(r) * ld;
    int32x4_t a0 = vdupq_n_s32(0), a1 = a0, a2 = a0, a3 = a0;
    for (int i = 0; i < full; i += 16) {
      const uint8x16_t x = vld1q_u8(u + i);
      a0 = vusdotq_s32(a0, x, vld1q_s8(p + i));
      a1 = vusdotq_s32(a1, x, vld1q_s8(p + ld + i));
      a2 = vusdotq_s32(a2, x, vld1q_s8(p + 2 * ld + i));
      a3 = vusdotq_s32(a3, x, vld1q_s8(p + 3 * ld + i));
    }
    out[r] = vaddvq_s32(a0) + tail(p);
    out[r + 1] = vaddvq_s32(a1) + tail(p + ld);
    out[r + 2] = vaddvq_s32(a2) + tail(p + 2 * ld);
    out[r + 3] = vaddvq_s32(a3) + tail(p + 3 * ld);
  }
  for (; r < rows; ++r) {
    const int8_t* p = q + static_cast<size_t>(r) * ld;
    int32x4_t a = vdupq_n_s32(0);
    for (int i = 0; i < full; i += 16) a = vusdotq_s32(a, vld1q_u8(u + i), vld1q_s8(p + i));
    out[r] = vaddvq_s32(a) + tail(p);
  }
}
#endif  // MT_ARM64_KERNELS

bool cpu_supports(Int8Kernel k) {
  switch (k) {
    case Int8Kernel::kPortable:
      return true;
#if MT_X86_KERNELS
    case Int8Kernel::kAvx2:
      return __builtin_cpu_supports("avx2");
    case Int8Kernel::kAvxVnni:
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("avxvnni");
    case Int8Kernel::kAvx512Vnni:
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
             __builtin_cpu_supports("avx512vnni");
#endif
#if MT_ARM64_KERNELS
    case Int8Kernel::kDotprod:
      return (getauxval(AT_HWCAP) & HWCAP_ASIMDDP) != 0;
    case Int8Kernel::kI8mm:
      return (getauxval(AT_HWCAP2) & HWCAP2_I8MM) != 0;
#endif
    default:
      return false;
  }
}

// Each architecture's in the order of their speed (a CPU has only its own).
constexpr Int8Kernel kAllKernels[] = {Int8Kernel::kPortable, Int8Kernel::kAvx2,
                                      Int8Kernel::kAvxVnni,  Int8Kernel::kAvx512Vnni,
                                      Int8Kernel::kDotprod,  Int8Kernel::kI8mm};

// The best kernel this CPU has, or the one MT_INT8_KERNEL names when the CPU has it.
Int8Kernel initial_kernel() {
  Int8Kernel best = Int8Kernel::kPortable;
  for (Int8Kernel k : kAllKernels)
    if (cpu_supports(k)) best = k;
  if (const char* forced = std::getenv("MT_INT8_KERNEL"); forced != nullptr && *forced != '\0') {
    for (Int8Kernel k : kAllKernels)
      if (std::strcmp(forced, int8_kernel_name(k)) == 0 && cpu_supports(k)) return k;
  }
  return best;
}

std::atomic<Int8Kernel> g_kernel{initial_kernel()};

// `sums`: each row's Σ q (the dot-product kernel adds back its shift of u).
void gemv_u8s8(const int8_t* q, int rows, int cols, int ld, const uint8_t* u,
               [[maybe_unused]] const int32_t* sums, int32_t* out) {
  switch (g_kernel.load(std::memory_order_relaxed)) {
#if MT_ARM64_KERNELS
    case Int8Kernel::kI8mm:
      return gemv_i8mm(q, rows, cols, ld, u, out);
    case Int8Kernel::kDotprod:
      return gemv_dotprod(q, rows, cols, ld, u, sums, out);
#endif
#if MT_X86_KERNELS
    case Int8Kernel::kAvx512Vnni:
      return gemv_avx512_vnni(q, rows, cols, ld, u, out);
    case Int8Kernel::kAvxVnni:
      return gemv_avx_vnni(q, rows, cols, ld, u, out);
    case Int8Kernel::kAvx2:
      return gemv_avx2(q, rows, cols, ld, u, out);
#endif
    default:
      return gemv_portable(q, rows, cols, ld, u, out);
  }
}

// On x86 a copy of the small loops below for AVX-512 and AVX2 is picked at load (ifunc), as
// the release build targets plain x86-64.
#if MT_X86_KERNELS
#define MT_VECTOR_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define MT_VECTOR_CLONES
#endif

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

const char* int8_kernel_name(Int8Kernel k) {
  switch (k) {
    case Int8Kernel::kPortable:
      return "portable";
    case Int8Kernel::kAvx2:
      return "avx2";
    case Int8Kernel::kAvxVnni:
      return "avx-vnni";
    case Int8Kernel::kAvx512Vnni:
      return "avx512-vnni";
    case Int8Kernel::kDotprod:
      return "dotprod";
    case Int8Kernel::kI8mm:
      return "i8mm";
  }
  return "?";
}

std::vector<Int8Kernel> int8_kernels() {
  std::vector<Int8Kernel> out;
  for (Int8Kernel k : kAllKernels)
    if (cpu_supports(k)) out.push_back(k);
  return out;
}

Int8Kernel int8_kernel() { return g_kernel.load(); }

bool use_int8_kernel(Int8Kernel k) {
  if (!cpu_supports(k)) return false;
  g_kernel.store(k);
  return true;
}

void use_best_int8_kernel() { g_kernel.store(int8_kernels().back()); }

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
  gemv_u8s8(q, rows, cols, ld, x.u.data(), sums.data(), dots.data());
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
