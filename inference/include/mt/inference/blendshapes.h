// Blendshape weights from meshes (issue 20, docs/avatars.md): each frame the daemon publishes is
// a face mesh; avatars rigged with blendshapes want weights. The face model's expression shapes
// are vertex offsets independent of the person (ICT FaceKit: p = face + Σ_j w_j · E_j, with
// w_j ∈ [0, 1]), so the weights of a mesh of a known template are the bounded least-squares
// fit of (mesh − template) on the E_j:
//
//   w = argmin_{0 ≤ w ≤ 1} Σ_{v ∈ S} ‖ mesh_v − template_v − Σ_j w_j E_j,v ‖²
//
// over a fixed subset S of the vertices (BlendshapeSolverOptions::max_vertices: every shape's
// most-moving vertices first, so each stays observable, then the other moving vertices evenly;
// all of them when it is 0). The normal matrix G = Σ_S E_jᵀE_k and its inverse are computed
// once; a frame costs one pass over S (the right-hand side), the unconstrained optimum clipped
// to the box as the start, and a projected Gauss-Seidel (coordinate descent) solve of the
// box-constrained problem from there, which converges to the exact minimiser (G is positive
// definite: a tiny ridge keeps it so). Temporal smoothing, when asked for, is a one-pole
// low-pass on the solved weights.
//
// The expression shapes ship beside the model as a file the lab writes from the face model
// (`meshtalk-lab facekit template` writes template.ply and expressions.bin), in the device
// model file's container (docs/runtime.md, "Device model files") with meta.json
// {"kind": "expression-basis", "names": [...], "vertex_count": V} and one f32 array
// "offsets" [K, V, 3].
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mt/core/error.h"

namespace mt::inference {

struct ExpressionBasis {
  std::vector<std::string> names;  // K names, in the file's order (ICT FaceKit's: ARKit style)
  uint32_t vertex_count = 0;       // V
  std::vector<float> offsets;      // K × V × 3, millimetres at weight 1
  bool operator==(const ExpressionBasis&) const = default;
  uint32_t count() const { return static_cast<uint32_t>(names.size()); }
  std::span<const float> shape(uint32_t k) const {
    return std::span<const float>(offsets).subspan(std::size_t{k} * vertex_count * 3,
                                                   std::size_t{vertex_count} * 3);
  }
};

// kNotFound / kInvalidArgument (no regular file), kBadFormat (not this container, or another
// kind of file in it), kCorrupt (checksum, shapes, names, non-finite offsets): each naming the
// file.
Expected<ExpressionBasis> read_expression_basis(const std::string& path);
// Whether a container's meta.json is an expression basis's (Model::load refuses it as such).
bool is_expression_basis_meta(const std::string& meta_json);
// Written atomically; `source` goes into meta.json (where the shapes came from).
Status write_expression_basis(const std::string& path, const ExpressionBasis& basis,
                              std::string_view source);

struct BlendshapeSolverOptions {
  uint32_t max_vertices = 512;  // |S|; 0: every vertex that any shape moves
  float smoothing = 0.0f;       // [0, 1): w_t = s·w_{t-1} + (1 − s)·solved; 0: none
  int max_sweeps = 64;          // Gauss-Seidel sweeps per frame at most
  float tolerance = 1e-5f;      // stop when no weight moved more than this in a sweep
};

class BlendshapeSolver {
 public:
  // `template_positions`: V×3, the face the meshes are of (the model's template). kInvalidArgument
  // when the sizes disagree or the options are out of range, kBadFormat when the shapes are
  // degenerate (one moves nothing).
  static Expected<BlendshapeSolver> create(const ExpressionBasis& basis,
                                           std::span<const float> template_positions,
                                           const BlendshapeSolverOptions& options = {});

  // The K weights of `mesh` (V×3) into `weights` (K). kInvalidArgument on wrong sizes; a mesh
  // with non-finite positions gives the previous frame's weights (zeros at first) and
  // kInvalidArgument. Not thread-safe (scratch, and the previous frame for smoothing).
  Status solve(std::span<const float> mesh, std::span<float> weights);
  // Forget the previous frame (smoothing): the next solve is taken as it is.
  void reset();
  // template + Σ_j weights_j · E_j into `out` (V×3).
  Status recompose(std::span<const float> weights, std::span<float> out) const;

  uint32_t count() const { return k_; }
  uint32_t vertex_count() const { return v_; }
  const std::vector<std::string>& names() const { return names_; }
  const std::vector<uint32_t>& solve_vertices() const { return subset_; }  // S, ascending
  int last_sweeps() const { return sweeps_; }  // Gauss-Seidel sweeps of the last solve

 private:
  BlendshapeSolver() = default;
  uint32_t k_ = 0, v_ = 0, kpad_ = 0;
  std::vector<std::string> names_;
  std::vector<float> template_;       // V×3
  std::vector<float> shapes_;         // K × V×3 (recompose)
  std::vector<uint32_t> subset_;      // S
  std::vector<float> rows_;           // 3|S| rows of kpad_ floats: E_j at the row's coordinate
  std::vector<float> template_rows_;  // 3|S|: the template at S
  std::vector<double> gram_;          // K×K, with the ridge
  std::vector<double> inverse_;       // K×K: G⁻¹
  std::vector<double> w_, rhs_;       // the solution, this frame's Eᵀd
  std::vector<float> smoothed_;
  std::vector<float> acc_;        // kpad_: the right-hand side as it is summed
  std::vector<double> residual_;  // K: rhs − Gw during the solve
  int sweeps_ = 0;
  bool have_previous_ = false;
  BlendshapeSolverOptions options_;
};

}  // namespace mt::inference
