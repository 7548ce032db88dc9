// The device model file animates the same face on every CPU: the native (x86) build writes a
// reference animation of the test models (make_test_models.sh: `meshtalk-lab animate --argmax`
// of one test sequence), and this test streams the same audio through a new Animator and
// compares every frame with it. Natively it pins the test's path to the tool's; cross-built,
// under qemu (scripts/cross-arm64.sh), it compares arm64's mel front end, int8 kernels and
// float steps with x86's.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "mt/inference/animator.h"
#include "mt/inference/int8_kernel.h"
#include "mt/inference/model.h"
#include "mt/mesh/mesh_io.h"
#include "mt/sim/wav_file.h"

namespace mt::inference {
namespace {

const std::string kModels = MT_TEST_MODELS;

std::string frame_file(int64_t index) {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%06lld.ply", static_cast<long long>(index));
  return kModels + "/reference/" + name;
}

TEST(ArchReference, TheDeviceModelAnimatesTheSameFaceAsTheReferenceMadeOnX86) {
  auto model = Model::load(kModels + "/model_int8.mtd");
  ASSERT_TRUE(model.ok()) << model.error().message();
  auto face = mesh::read_mesh(kModels + "/template.ply");
  ASSERT_TRUE(face.ok()) << face.error().message();
  auto clip = sim::read_audio_file(kModels + "/reference.wav");
  ASSERT_TRUE(clip.ok()) << clip.error().message();
  ASSERT_EQ(clip->sample_rate, 16000);
  ASSERT_EQ(clip->channels, 1);
  auto animator = Animator::create(*model, face->positions, {.seed = 1, .argmax = true});
  ASSERT_TRUE(animator.ok()) << animator.error().message();

  int64_t frames = 0;
  double largest = 0.0;  // mm
  int64_t worst = -1;
  const FrameCallback compare = [&](const AnimatedFrame& f) {
    ++frames;
    auto reference = mesh::read_mesh(frame_file(f.index));
    ASSERT_TRUE(reference.ok()) << reference.error().message();
    ASSERT_EQ(reference->positions.size(), f.positions.size());
    for (size_t i = 0; i < f.positions.size(); ++i) {
      const double d = std::abs(double{f.positions[i]} - reference->positions[i]);
      if (d > largest) largest = d, worst = f.index;
    }
  };
  const std::span<const float> audio(clip->samples);
  const size_t hop = static_cast<size_t>((*model)->meta().mel.hop);  // 10 ms, as the device pushes
  for (size_t i = 0; i < audio.size(); i += hop)
    ASSERT_TRUE(
        (*animator)->push(audio.subspan(i, std::min(hop, audio.size() - i)), 0, compare).ok());
  ASSERT_TRUE((*animator)->finish(compare).ok());

  EXPECT_GT(frames, 30);
  EXPECT_FALSE(std::filesystem::exists(frame_file(frames))) << "the reference has more frames";
  // Integer kernels are exact everywhere; the float steps (mel, softmax, decoder) may round
  // differently in their last bits. 1 µm is far below anything a renderer shows.
  EXPECT_LE(largest, 1e-3) << "largest difference at frame " << worst;
  std::printf("reference: %lld frames, largest difference %.3g mm (int8 kernel %s)\n",
              static_cast<long long>(frames), largest, int8_kernel_name(int8_kernel()));
}

}  // namespace
}  // namespace mt::inference
