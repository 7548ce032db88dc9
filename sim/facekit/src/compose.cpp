// FaceModel's per-frame composition (compiled with -O3, see CMakeLists.txt). Mode-major: each
// non-zero mode's V×3 offsets stream through once, contiguously (the output, 80 KiB for the
// narrow face, stays in L2). Blocking the output across modes was measured 3× slower on the
// mapped 4 KiB pages (100 concurrent streams thrash the TLB and the prefetchers). Every
// element sees the same sequence of multiply-adds (modes in order) whichever entry point is
// used, so compose(c, w) == apply_expression(identity_face(c), w) bit for bit.
#include <algorithm>
#include <cstring>

#include "finite.h"
#include "mt/facekit/face_model.h"

namespace mt::facekit {

namespace {

// y[0, n) += Σ_k coeffs[k] · basis[k·stride + (0, n)], skipping zero coefficients.
void accumulate(const float* basis, std::size_t stride, std::span<const float> coeffs,
                float* __restrict y, std::size_t n) {
  for (std::size_t k = 0; k < coeffs.size(); ++k) {
    const float c = coeffs[k];
    if (c == 0.0f) continue;
    const float* __restrict x = basis + k * stride;
    for (std::size_t i = 0; i < n; ++i) y[i] += c * x[i];
  }
}

Status check_size(const char* what, std::size_t got, std::size_t want, bool may_be_empty) {
  if (got == want || (may_be_empty && got == 0)) return Status::Ok();
  return Error(Errc::kInvalidArgument, std::string(what) + " has " + std::to_string(got) +
                                           " values, expected " + std::to_string(want) +
                                           (may_be_empty ? " (or none)" : ""));
}

}  // namespace

Status FaceModel::identity_face(std::span<const float> identity, std::span<float> out) const {
  const std::size_t n = std::size_t{vertex_count_} * 3;
  MT_RETURN_IF_ERROR(check_size("identity_face: identity", identity.size(), identity_count_, true));
  MT_RETURN_IF_ERROR(check_size("identity_face: out", out.size(), n, false));
  std::memcpy(out.data(), neutral_.data(), n * sizeof(float));
  accumulate(identities_.get(), basis_stride_, identity, out.data(), n);
  return Status::Ok();
}

Status FaceModel::apply_expression(std::span<const float> face, std::span<const float> weights,
                                   std::span<float> out) const {
  const std::size_t n = std::size_t{vertex_count_} * 3;
  MT_RETURN_IF_ERROR(check_size("apply_expression: face", face.size(), n, false));
  MT_RETURN_IF_ERROR(check_size("apply_expression: weights", weights.size(), names_.size(), true));
  MT_RETURN_IF_ERROR(check_size("apply_expression: out", out.size(), n, false));
  if (face.data() != out.data()) std::memcpy(out.data(), face.data(), n * sizeof(float));
  accumulate(expressions_.get(), basis_stride_, weights, out.data(), n);
  return Status::Ok();
}

Status FaceModel::compose(std::span<const float> identity, std::span<const float> weights,
                          std::span<float> out) const {
  const std::size_t n = std::size_t{vertex_count_} * 3;
  MT_RETURN_IF_ERROR(check_size("compose: identity", identity.size(), identity_count_, true));
  MT_RETURN_IF_ERROR(check_size("compose: weights", weights.size(), names_.size(), true));
  MT_RETURN_IF_ERROR(check_size("compose: out", out.size(), n, false));
  std::memcpy(out.data(), neutral_.data(), n * sizeof(float));
  accumulate(identities_.get(), basis_stride_, identity, out.data(), n);
  accumulate(expressions_.get(), basis_stride_, weights, out.data(), n);
  return Status::Ok();
}

namespace detail {

bool all_finite(const float* v, std::size_t n) {
  // A float is NaN or ±inf exactly when its exponent bits are all ones.
  constexpr uint32_t kExponent = 0x7f800000u;
  constexpr std::size_t kChunk = 4096;  // values between early exits
  for (std::size_t b = 0; b < n; b += kChunk) {
    const std::size_t len = std::min(kChunk, n - b);
    uint32_t any_bad = 0;
    for (std::size_t i = 0; i < len; ++i) {
      uint32_t u;
      std::memcpy(&u, v + b + i, sizeof u);
      any_bad |= static_cast<uint32_t>((u & kExponent) == kExponent);
    }
    if (any_bad != 0) return false;
  }
  return true;
}

}  // namespace detail
}  // namespace mt::facekit
