// Blendshape weights from meshes. Contract: include/mt/inference/blendshapes.h.
#include "mt/inference/blendshapes.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numeric>

#include "native_file.h"

namespace mt::inference {
namespace {

constexpr const char* kKind = "expression-basis";
constexpr float kMovesMm = 1e-4f;  // a vertex a shape moves less than this is not moved by it
constexpr double kRidge = 1e-7;    // × the mean diagonal: keeps the normal matrix definite

}  // namespace

bool is_expression_basis_meta(const std::string& meta_json) {
  const nlohmann::json meta = nlohmann::json::parse(meta_json, nullptr, false);
  if (!meta.is_object()) return false;
  const auto kind = meta.find("kind");  // any type: a forged model file must not make it throw
  return kind != meta.end() && kind->is_string() && kind->get<std::string>() == kKind;
}

Expected<ExpressionBasis> read_expression_basis(const std::string& path) {
  auto file = NativeFile::open(path);
  if (!file.ok()) return file.error();
  auto bad = [&](const std::string& why) { return Error(Errc::kCorrupt, path + ": " + why); };
  if (!is_expression_basis_meta((*file)->meta_json()))
    return Error(Errc::kBadFormat, path +
                                       ": not an expression-basis file (its meta.json has no "
                                       "\"kind\": \"expression-basis\"; a model file?)");
  const nlohmann::json meta = nlohmann::json::parse((*file)->meta_json(), nullptr, false);
  ExpressionBasis b;
  const auto names = meta.find("names");
  const auto vertices = meta.find("vertex_count");
  if (names == meta.end() || !names->is_array() || names->empty())
    return bad("meta.json has no list of shape names");
  for (const auto& n : *names) {
    if (!n.is_string() || n.get<std::string>().empty())
      return bad("meta.json's names hold something that is not a name");
    b.names.push_back(n.get<std::string>());
  }
  if (vertices == meta.end() || !vertices->is_number_unsigned() || *vertices == 0 ||
      *vertices > 1'000'000u)
    return bad("meta.json's vertex_count is missing or out of range");
  b.vertex_count = vertices->get<uint32_t>();
  auto offsets = (*file)->f32("offsets", {b.count(), b.vertex_count, 3});
  if (!offsets.ok()) return offsets.error();
  for (float x : *offsets)
    if (!std::isfinite(x)) return bad("offsets holds a value that is not finite");
  b.offsets.assign(offsets->begin(), offsets->end());
  return b;
}

Status write_expression_basis(const std::string& path, const ExpressionBasis& basis,
                              std::string_view source) {
  if (basis.names.empty() || basis.vertex_count == 0 ||
      basis.offsets.size() != std::size_t{basis.count()} * basis.vertex_count * 3)
    return Error(Errc::kInvalidArgument,
                 path + ": the expression basis's names, vertex count and offsets disagree");
  nlohmann::json meta;
  meta["kind"] = kKind;
  meta["names"] = basis.names;
  meta["vertex_count"] = basis.vertex_count;
  meta["source"] = std::string(source);
  NativeFileWriter f;
  f.add("offsets", {basis.count(), basis.vertex_count, 3}, std::span<const float>(basis.offsets));
  return f.write(path, meta.dump(1));
}

Expected<BlendshapeSolver> BlendshapeSolver::create(const ExpressionBasis& basis,
                                                    std::span<const float> template_positions,
                                                    const BlendshapeSolverOptions& o) {
  const uint32_t k = basis.count(), v = basis.vertex_count;
  if (k == 0 || basis.offsets.size() != std::size_t{k} * v * 3)
    return Error(Errc::kInvalidArgument,
                 "blendshape solver: the expression basis is empty or "
                 "its offsets do not fit its names and vertex count");
  if (template_positions.size() != std::size_t{v} * 3)
    return Error(Errc::kInvalidArgument, "blendshape solver: the template has " +
                                             std::to_string(template_positions.size() / 3) +
                                             " vertices, the expression "
                                             "shapes " +
                                             std::to_string(v));
  if (!(o.smoothing >= 0.0f && o.smoothing < 1.0f) || o.max_sweeps < 1 || !(o.tolerance > 0.0f))
    return Error(Errc::kInvalidArgument,
                 "blendshape solver: smoothing must be in [0, 1), max_sweeps ≥ 1, tolerance > 0");

  // How far each shape moves each vertex.
  std::vector<float> motion(std::size_t{k} * v);
  std::vector<char> moving(v, 0);
  for (uint32_t j = 0; j < k; ++j) {
    const std::span<const float> e = basis.shape(j);
    float most = 0.0f;
    for (uint32_t i = 0; i < v; ++i) {
      const float m = std::hypot(e[3 * i], e[3 * i + 1], e[3 * i + 2]);
      motion[std::size_t{j} * v + i] = m;
      most = std::max(most, m);
      if (m > kMovesMm) moving[i] = 1;
    }
    if (!(most > kMovesMm))
      return Error(Errc::kBadFormat,
                   "blendshape solver: the shape " + basis.names[j] + " moves no vertex");
  }
  std::vector<uint32_t> candidates;
  for (uint32_t i = 0; i < v; ++i)
    if (moving[i]) candidates.push_back(i);

  // S: each shape's most-moved vertices, then the rest of the moving ones evenly.
  std::vector<char> chosen(v, 0);
  std::vector<uint32_t> subset;
  if (o.max_vertices == 0 || o.max_vertices >= candidates.size()) {
    subset = candidates;
  } else {
    const uint32_t per_shape = std::max<uint32_t>(1, o.max_vertices / (2 * k));
    std::vector<uint32_t> order;
    for (uint32_t j = 0; j < k; ++j) {
      order = candidates;
      const float* m = &motion[std::size_t{j} * v];
      const auto n = std::min<std::size_t>(per_shape, order.size());
      std::partial_sort(
          order.begin(), order.begin() + static_cast<std::ptrdiff_t>(n), order.end(),
          [&](uint32_t a, uint32_t b) { return m[a] > m[b] || (m[a] == m[b] && a < b); });
      for (std::size_t t = 0; t < n && subset.size() < o.max_vertices; ++t) {
        if (!chosen[order[t]]) {
          chosen[order[t]] = 1;
          subset.push_back(order[t]);
        }
      }
    }
    std::vector<uint32_t> rest;
    for (uint32_t i : candidates)
      if (!chosen[i]) rest.push_back(i);
    const std::size_t want = o.max_vertices - subset.size();
    for (std::size_t t = 0; t < want && t < rest.size(); ++t)
      subset.push_back(rest[t * rest.size() / want]);
    std::sort(subset.begin(), subset.end());
  }

  BlendshapeSolver s;
  s.k_ = k;
  s.v_ = v;
  s.kpad_ = (k + 15) / 16 * 16;
  s.names_ = basis.names;
  s.template_.assign(template_positions.begin(), template_positions.end());
  s.shapes_ = basis.offsets;
  s.subset_ = std::move(subset);
  const std::size_t rows = s.subset_.size() * 3;
  s.rows_.assign(rows * s.kpad_, 0.0f);
  s.template_rows_.resize(rows);
  for (std::size_t t = 0; t < s.subset_.size(); ++t) {
    for (uint32_t c = 0; c < 3; ++c) {
      const std::size_t r = 3 * t + c, at = std::size_t{3} * s.subset_[t] + c;
      s.template_rows_[r] = template_positions[at];
      for (uint32_t j = 0; j < k; ++j)
        s.rows_[r * s.kpad_ + j] = basis.offsets[std::size_t{j} * v * 3 + at];
    }
  }
  s.gram_.assign(std::size_t{k} * k, 0.0);
  for (std::size_t r = 0; r < rows; ++r) {
    const float* row = &s.rows_[r * s.kpad_];
    for (uint32_t a = 0; a < k; ++a) {
      if (row[a] == 0.0f) continue;
      for (uint32_t b = a; b < k; ++b)
        s.gram_[std::size_t{a} * k + b] += static_cast<double>(row[a]) * row[b];
    }
  }
  double trace = 0.0;
  for (uint32_t a = 0; a < k; ++a) {
    trace += s.gram_[std::size_t{a} * k + a];
    for (uint32_t b = 0; b < a; ++b)
      s.gram_[std::size_t{a} * k + b] = s.gram_[std::size_t{b} * k + a];
  }
  const double ridge = kRidge * trace / k;
  for (uint32_t a = 0; a < k; ++a) s.gram_[std::size_t{a} * k + a] += ridge;
  // G⁻¹ by Gauss-Jordan (K is small, once): the unconstrained optimum each frame starts from.
  {
    std::vector<double> m = s.gram_, inv(std::size_t{k} * k, 0.0);
    for (uint32_t a = 0; a < k; ++a) inv[std::size_t{a} * k + a] = 1.0;
    for (uint32_t c = 0; c < k; ++c) {
      const double p = m[std::size_t{c} * k + c];  // positive: G is definite, no pivoting
      for (uint32_t j = 0; j < k; ++j) {
        m[std::size_t{c} * k + j] /= p;
        inv[std::size_t{c} * k + j] /= p;
      }
      for (uint32_t r = 0; r < k; ++r) {
        if (r == c) continue;
        const double f = m[std::size_t{r} * k + c];
        if (f == 0.0) continue;
        for (uint32_t j = 0; j < k; ++j) {
          m[std::size_t{r} * k + j] -= f * m[std::size_t{c} * k + j];
          inv[std::size_t{r} * k + j] -= f * inv[std::size_t{c} * k + j];
        }
      }
    }
    s.inverse_ = std::move(inv);
  }
  s.w_.assign(k, 0.0);
  s.rhs_.assign(k, 0.0);
  s.smoothed_.assign(k, 0.0f);
  s.acc_.assign(s.kpad_, 0.0f);
  s.residual_.assign(k, 0.0);
  s.options_ = o;
  return s;
}

void BlendshapeSolver::reset() {
  std::fill(smoothed_.begin(), smoothed_.end(), 0.0f);
  have_previous_ = false;
}

Status BlendshapeSolver::solve(std::span<const float> mesh, std::span<float> weights) {
  if (mesh.size() != template_.size() || weights.size() != k_)
    return Error(Errc::kInvalidArgument,
                 "blendshape solver: a mesh of " + std::to_string(mesh.size() / 3) +
                     " vertices and " + std::to_string(weights.size()) + " weights, expected " +
                     std::to_string(v_) + " and " + std::to_string(k_));
  // The right-hand side Eᵀ(mesh − template) over S: one pass over the rows, accumulated per
  // shape (vectorised across the shapes: each lane its own sum, no reassociation).
  std::vector<float>& acc = acc_;
  std::fill(acc.begin(), acc.end(), 0.0f);
  bool finite = true;
  for (std::size_t t = 0; t < subset_.size(); ++t) {
    const float* p = &mesh[std::size_t{3} * subset_[t]];
    for (uint32_t c = 0; c < 3; ++c) {
      const std::size_t r = 3 * t + c;
      const float d = p[c] - template_rows_[r];
      finite = finite && std::isfinite(d);
      const float* row = &rows_[r * kpad_];
      for (uint32_t j = 0; j < kpad_; ++j) acc[j] += d * row[j];
    }
  }
  if (!finite) {
    for (uint32_t j = 0; j < k_; ++j) weights[j] = have_previous_ ? smoothed_[j] : 0.0f;
    return Error(Errc::kInvalidArgument, "blendshape solver: the mesh has non-finite positions");
  }
  for (uint32_t j = 0; j < k_; ++j) rhs_[j] = acc[j];

  // Projected Gauss-Seidel on ½wᵀGw − rhsᵀw over the box [0, 1]^K, keeping the residual r = rhs −
  // Gw up to date: a coordinate's step changes r by one column of G (a vectorised update), so a
  // sweep costs K² independent multiply-adds. The start: the unconstrained optimum G⁻¹·rhs clipped
  // to the box (the answer itself when the mesh's weights are inside it, as every true mesh's are:
  // one sweep confirms it).
  std::vector<double>& r = residual_;
  for (uint32_t a = 0; a < k_; ++a) {
    const double* g = &inverse_[std::size_t{a} * k_];
    double dot = 0.0;
    for (uint32_t b = 0; b < k_; ++b) dot += g[b] * rhs_[b];
    w_[a] = std::clamp(dot, 0.0, 1.0);
  }
  for (uint32_t a = 0; a < k_; ++a) {
    const double* g = &gram_[std::size_t{a} * k_];
    double dot = 0.0;
    for (uint32_t b = 0; b < k_; ++b) dot += g[b] * w_[b];
    r[a] = rhs_[a] - dot;
  }
  sweeps_ = 0;
  for (int sweep = 0; sweep < options_.max_sweeps; ++sweep) {
    ++sweeps_;
    double moved = 0.0;
    for (uint32_t a = 0; a < k_; ++a) {
      const double* g = &gram_[std::size_t{a} * k_];  // row a = column a (G is symmetric)
      const double next = std::clamp(w_[a] + r[a] / g[a], 0.0, 1.0);
      const double step = next - w_[a];
      if (step == 0.0) continue;
      w_[a] = next;
      moved = std::max(moved, std::abs(step));
      for (uint32_t b = 0; b < k_; ++b) r[b] -= step * g[b];
    }
    if (moved < options_.tolerance) break;
  }
  const float s = have_previous_ ? options_.smoothing : 0.0f;
  for (uint32_t j = 0; j < k_; ++j) {
    smoothed_[j] = s * smoothed_[j] + (1.0f - s) * static_cast<float>(w_[j]);
    weights[j] = smoothed_[j];
  }
  have_previous_ = true;
  return Status::Ok();
}

Status BlendshapeSolver::recompose(std::span<const float> weights, std::span<float> out) const {
  if (weights.size() != k_ || out.size() != template_.size())
    return Error(Errc::kInvalidArgument, "blendshape solver: recompose takes " +
                                             std::to_string(k_) + " weights and " +
                                             std::to_string(v_) + " vertices");
  std::copy(template_.begin(), template_.end(), out.begin());
  for (uint32_t j = 0; j < k_; ++j) {
    const float w = weights[j];
    if (w == 0.0f) continue;
    const float* e = &shapes_[std::size_t{j} * v_ * 3];
    for (std::size_t i = 0; i < out.size(); ++i) out[i] += w * e[i];
  }
  return Status::Ok();
}

}  // namespace mt::inference
