// The 15 Oculus (OVR LipSync) visemes from ARKit's mouth weights, for avatars rigged for lip
// sync only (Ready Player Me, VRM's vowel presets; issue 20, docs/avatars.md "Visemes").
//
// Each viseme has a pose: the mean ARKit mouth weights of the talker's frames at the middle of
// the phonemes it stands for (kVisemePoses, measured by `meshtalk-lab visemes` on the training
// split and written into visemes.cpp). A frame's visemes are the bounded fit of its mouth
// weights m on those poses,
//
//     c = argmin over 0 ≤ c ≤ 1 of ‖ m − Σ_k c_k P_k ‖² + λ ‖c‖²
//
// over the 14 visemes that are not silence (λ a small ridge: several consonants differ only by
// the tongue, so their poses nearly coincide; projected Gauss-Seidel on the 14 × 14 normal
// matrix), scaled down to Σ c = 1 where it is more, and sil = 1 − Σ c: weights that sum to 1,
// as OVR LipSync's do, and that an avatar adds up into the mouth the face makes.
#pragma once

#include <array>
#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"

namespace mt::inference {

inline constexpr std::size_t kVisemeCount = 15;
// OVR LipSync's order (sil PP FF TH DD kk CH SS nn RR aa E ih oh ou); the names are Ready
// Player Me's morph targets: "viseme_" + OVR's name, with I, O, U for ih, oh, ou.
inline constexpr std::array<const char*, kVisemeCount> kVisemeNames = {
    "viseme_sil", "viseme_PP", "viseme_FF", "viseme_TH", "viseme_DD",
    "viseme_kk",  "viseme_CH", "viseme_SS", "viseme_nn", "viseme_RR",
    "viseme_aa",  "viseme_E",  "viseme_I",  "viseme_O",  "viseme_U"};
// OVR's short names, in the same order ("sil", "PP", ...).
inline constexpr std::array<const char*, kVisemeCount> kOvrVisemeNames = {
    "sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "ih", "oh", "ou"};

// The ARKit shapes a pose is made of: the jaw's and the mouth's.
inline constexpr std::size_t kVisemeMouthShapes = 27;
extern const std::array<const char*, kVisemeMouthShapes> kVisemeMouthNames;
// Per viseme (kVisemeNames' order), its pose in kVisemeMouthNames' order; sil's is the rest
// pose (all 0).
extern const std::array<std::array<float, kVisemeMouthShapes>, kVisemeCount> kVisemePoses;

// The visemes that look alike from the lips, the jaw and the cheeks (the tongue's place is not
// seen): 0 silence, 1 lips closed (PP), 2 lip on teeth (FF), 3 the tongue's consonants (TH DD
// kk SS nn RR), 4 open (aa), 5 spread (E ih), 6 rounded or pushed out (oh ou, and CH: the lips
// of tS dZ S are pushed forward); -1 past the end. For measuring the fit (meshtalk-lab
// visemes) and its test.
int viseme_look(std::size_t viseme);

class VisemeFit {
 public:
  // `arkit_names`: the order of the weights fit() is given; kInvalidArgument naming the first
  // mouth shape they lack. `poses`: kVisemePoses unless measuring others.
  static Expected<VisemeFit> create(
      const std::vector<std::string>& arkit_names,
      const std::array<std::array<float, kVisemeMouthShapes>, kVisemeCount>& poses = kVisemePoses);
  // weights: one per name given to create(); visemes: kVisemeCount, in [0, 1], summing to 1.
  void fit(std::span<const float> weights, std::span<float> visemes) const;

 private:
  static constexpr std::size_t kFitted = kVisemeCount - 1;  // sil is what is left
  std::array<std::size_t, kVisemeMouthShapes> source_{};
  std::array<std::array<float, kVisemeMouthShapes>, kFitted> poses_{};
  std::array<std::array<float, kFitted>, kFitted> gram_{};  // P Pᵀ + λ I
};

}  // namespace mt::inference
