// The daemon's pipeline on simulated devices, in this process, on a fast-forward clock:
// microphone → ring → Animator → segment, what it publishes and how a reader sees it.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <mutex>

#include "../support/livelink_parser.h"
#include "../support/osc_receiver.h"
#include "../support/udp_receiver.h"
#include "daemon_test_util.h"
#include "mt/hostcommon/gpio_spec.h"
#include "mt/inference/animator.h"
#include "mt/inference/arkit.h"
#include "mt/inference/blendshapes.h"
#include "mt/inference/visemes.h"
#include "mt/mesh/mesh_io.h"

namespace mt::daemon {
namespace {

using testing::babble_clip;
using testing::DaemonRig;
using testing::FrameRecord;
using ::testing::HasSubstr;
using testing::RigOptions;
using testing::SegmentReader;

// Frames a finite clip of n samples gives: the Animator's push + finish contract.
uint64_t frames_for(std::size_t samples) { return samples * 30 / 16000; }

TEST(DaemonPipeline, PublishesOneFramePerThirtiethOfASecondNumberedWithoutGaps) {
  RigOptions o;
  o.clip = babble_clip(3.0);
  DaemonRig rig("rate", o);
  ASSERT_TRUE(rig.start().ok());

  const Status result = rig.sut().wait();  // the clip ends: the daemon finishes and stops

  EXPECT_TRUE(result.ok()) << result.error().message();
  const std::vector<FrameRecord> frames = rig.log().frames();
  ASSERT_EQ(frames.size(), frames_for(o.clip.samples.size()));
  for (std::size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(frames[i].number, i);
    if (i > 0) {
      const int64_t step = frames[i].capture_ns - frames[i - 1].capture_ns;
      EXPECT_NEAR(static_cast<double>(step), 1e9 / 30, 1e5) << "frame " << i;
    }
  }
  const DaemonStats st = rig.sut().stats();
  EXPECT_EQ(st.frames_published, frames.size());
  EXPECT_EQ(st.frames_dropped, 0u);
  EXPECT_EQ(st.frames_degraded, 0u);
  EXPECT_EQ(st.frames_muted, 0u);
  EXPECT_GT(st.frames_speech, 10u);   // babble has phrases...
  EXPECT_GT(st.frames_silence, 10u);  // ...and pauses
  EXPECT_EQ(st.frames_speech + st.frames_silence, frames.size());
}

TEST(DaemonPipeline, FramesAreTheModelsOwnStreamingOutputForTheSameSeed) {
  RigOptions o;
  o.clip = babble_clip(2.0, 11);
  o.keep_positions = true;
  o.configure = [](Config& c) { c.seed = 5; };
  DaemonRig rig("parity", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.sut().wait().ok());
  // The same audio through an Animator of our own, in one block.
  const Assets& assets = testing::shared_assets();
  auto reference = inference::Animator::create(assets.model, assets.template_positions, {5, false});
  ASSERT_TRUE(reference.ok());
  std::vector<std::vector<float>> expected;
  auto keep = [&](const inference::AnimatedFrame& f) {
    expected.emplace_back(f.positions.begin(), f.positions.end());
  };
  ASSERT_TRUE((*reference)->push(o.clip.samples, 0, keep).ok());
  ASSERT_TRUE((*reference)->finish(keep).ok());

  const auto got = rig.log().positions();

  ASSERT_EQ(got.size(), expected.size());
  float worst = 0;
  for (std::size_t f = 0; f < got.size(); ++f)
    for (std::size_t i = 0; i < got[f].size(); ++i)
      worst = std::max(worst, std::abs(got[f][i] - expected[f][i]));
  EXPECT_LT(worst, 1e-3f) << "mm";
}

TEST(DaemonPipeline, OnSilenceTheFaceStaysAliveNeverFrozen) {
  RigOptions o;
  o.clip = testing::silence_clip(3.0);
  o.keep_positions = true;
  DaemonRig rig("alive", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.sut().wait().ok());

  const auto frames = rig.log().frames();
  const auto positions = rig.log().positions();

  ASSERT_GT(frames.size(), 60u);
  for (const FrameRecord& f : frames) EXPECT_EQ(f.flags, MT_SHM_FLAG_SILENCE) << f.number;
  // Sampling from silence moves the face a little: consecutive frames are never all equal.
  float largest_motion = 0;
  for (std::size_t f = 1; f < positions.size(); ++f)
    for (std::size_t i = 0; i < positions[f].size(); ++i)
      largest_motion = std::max(largest_motion, std::abs(positions[f][i] - positions[f - 1][i]));
  EXPECT_GT(largest_motion, 0.01f) << "mm between frames";
}

TEST(DaemonPipeline, AReaderSeesEveryFrameWholeInOrderAndTheStatistics) {
  RigOptions o;
  o.clip = babble_clip(4.0);
  o.configure = [](Config& c) {
    c.slots = 512;  // a fast-forward daemon outpaces a descheduled reader by far
    c.status_interval_ms = 500;
  };
  DaemonRig rig("reader", o);
  SegmentReader reader(rig.segment());  // attaches as soon as the daemon creates the segment
  // The client API hands out the latest frame: a reader descheduled while the fast-forward
  // daemon publishes would skip some. Pace the daemon to the reader, as real time would.
  rig.log().set_tap([&](const PublishedFrame& f) {
    (void)reader.wait_seen(f.frame_number, std::chrono::milliseconds(2000));
  });
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.sut().wait().ok());
  ASSERT_TRUE(DaemonRig::eventually([&] { return reader.seen().size() >= rig.log().size(); }));
  reader.stop();

  const auto published = rig.log().frames();
  const auto seen = reader.seen();
  ASSERT_EQ(seen.size(), published.size());
  for (std::size_t i = 0; i < seen.size(); ++i) {
    EXPECT_EQ(seen[i].number, published[i].number);
    EXPECT_EQ(seen[i].checksum, published[i].checksum) << "frame " << i << " torn";
    EXPECT_EQ(seen[i].flags, published[i].flags);
  }
  const mt_client_stats st = reader.last_stats();
  EXPECT_EQ(st.frames_published, published.size());
  EXPECT_EQ(st.frames_dropped, 0u);
  EXPECT_EQ(st.audio_overruns, 0u);
  EXPECT_GT(st.latency_p50_us, 100'000u);  // the model's look-ahead alone is 125 ms
  EXPECT_GE(st.latency_p99_us, st.latency_p50_us);
}

// Issue 20: every frame carries ARKit's 52 blendshape weights, solved from its own mesh.
// Every published frame's weights, as the rig's frame log hands them over (on the inference
// thread); read once the daemon has stopped.
class PublishedWeights {
 public:
  explicit PublishedWeights(DaemonRig& rig) {
    rig.log().set_tap([this](const PublishedFrame& f) {
      std::lock_guard lock(mu_);
      frames_.emplace_back(f.weights.begin(), f.weights.end());
    });
  }
  std::vector<std::vector<float>> frames() const {
    std::lock_guard lock(mu_);
    return frames_;
  }

 private:
  mutable std::mutex mu_;
  std::vector<std::vector<float>> frames_;
};

TEST(DaemonPipeline, EveryFrameCarriesItsBlendshapeWeightsInTheSegment) {
  RigOptions o;
  o.clip = babble_clip(3.0, 4);
  o.keep_positions = true;
  DaemonRig rig("weights", o);
  PublishedWeights published(rig);
  SegmentReader reader(rig.segment());
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(DaemonRig::eventually([&] { return reader.attached(); }));
  const std::vector<std::string> names = reader.weight_names();
  ASSERT_EQ(names.size(), 52u + inference::kVisemeCount);
  EXPECT_EQ(names[0], "eyeBlinkLeft");
  EXPECT_EQ(names[17], "jawOpen");
  EXPECT_EQ(names[51], "tongueOut");
  EXPECT_EQ(names[52], "viseme_sil");
  EXPECT_EQ(names[53], "viseme_PP");
  ASSERT_TRUE(rig.sut().wait().ok());
  reader.stop();
  const auto weights = published.frames();
  for (const SegmentReader::Seen& seen : reader.seen()) {  // what a reader got is what was sent
    ASSERT_LT(seen.number, weights.size());
    EXPECT_EQ(seen.weights, weights[seen.number]) << "frame " << seen.number;
  }

  const auto frames = rig.log().frames();
  const auto positions = rig.log().positions();
  ASSERT_EQ(weights.size(), frames.size());
  // The same weights from a solver of our own on the published meshes.
  const Assets& assets = testing::shared_assets();
  ASSERT_TRUE(assets.expressions) << "expressions.bin beside the test model";
  auto solver = inference::BlendshapeSolver::create(*assets.expressions, assets.template_positions);
  ASSERT_TRUE(solver.ok());
  auto arkit = inference::ArkitMapping::create(assets.expressions->names);
  ASSERT_TRUE(arkit.ok());
  const std::vector<std::string> arkit_names(names.begin(), names.begin() + 52);
  auto visemes = inference::VisemeFit::create(arkit_names);
  ASSERT_TRUE(visemes.ok());
  float largest = 0, largest_viseme = 0;
  std::vector<float> solved(assets.expressions->count()), expected(52),
      expected_visemes(inference::kVisemeCount);
  for (std::size_t f = 0; f < frames.size(); ++f) {
    ASSERT_EQ(weights[f].size(), names.size());
    ASSERT_TRUE(solver->solve(positions[f], solved).ok());
    arkit->map(solved, expected);
    visemes->fit(expected, expected_visemes);
    for (std::size_t j = 0; j < names.size(); ++j) {
      const float want = j < 52 ? expected[j] : expected_visemes[j - 52];
      EXPECT_GE(weights[f][j], 0.0f);
      EXPECT_LE(weights[f][j], 1.0f);
      EXPECT_NEAR(weights[f][j], want, 1e-6) << "frame " << f << " weight " << names[j];
      if (j < 52) largest = std::max(largest, weights[f][j]);
      if (j > 52) largest_viseme = std::max(largest_viseme, weights[f][j]);  // not sil
    }
  }
  EXPECT_GT(largest, 0.1f) << "a talking face moves some shape";
  EXPECT_GT(largest_viseme, 0.1f) << "and shows some viseme other than silence";
}

TEST(DaemonPipeline, WithoutExpressionShapesTheSegmentCarriesNoWeights) {
  RigOptions o;
  o.clip = babble_clip(1.0);
  o.configure = [](Config& c) { c.expressions = "none"; };
  DaemonRig rig("noweights", o);
  SegmentReader reader(rig.segment());
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(DaemonRig::eventually([&] { return reader.attached(); }));
  EXPECT_TRUE(reader.weight_names().empty());
  ASSERT_TRUE(rig.sut().wait().ok());
  reader.stop();
  EXPECT_EQ(rig.sut().stats().model.find("blendshapes"), std::string::npos);
}

// Issue 20: [output.livelink] sends each frame's weights as a Live Link Face packet.
TEST(DaemonOutputs, LiveLinkPacketsCarryEachFramesWeights) {
  mt::testing::UdpReceiver rx;
  RigOptions o;
  o.clip = babble_clip(2.0, 6);
  o.configure = [&](Config& c) {
    c.livelink_enabled = true;
    c.livelink_port = rx.port();
    c.livelink_subject = "test-face";
  };
  DaemonRig rig("livelink", o);
  PublishedWeights published(rig);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.sut().wait().ok());

  std::vector<mt::testing::ParsedLiveLink> packets;
  while (auto datagram = rx.receive(500)) {
    auto p = mt::testing::parse_livelink(*datagram);
    ASSERT_TRUE(p.has_value()) << "a packet the parser of the description reads";
    packets.push_back(*p);
  }
  const auto weights = published.frames();
  ASSERT_EQ(packets.size(), weights.size());
  for (std::size_t i = 0; i < packets.size(); ++i) {
    const auto& p = packets[i];
    EXPECT_EQ(p.subject, "test-face");
    EXPECT_EQ(p.frame, static_cast<int32_t>(i));
    EXPECT_EQ(p.fps_num, 30);
    ASSERT_EQ(p.values.size(), 61u);
    for (int j = 0; j < 52; ++j) EXPECT_EQ(p.values[j], weights[i][j]) << "frame " << i << " " << j;
  }
  const DaemonStats st = rig.sut().stats();
  EXPECT_EQ(st.output_sent, packets.size());
  EXPECT_EQ(st.output_dropped, 0u);
}

// Issue 20: [output.osc] sends each frame's weights as VMC messages (Perfect Sync clip names),
// beside Live Link: two senders at once.
TEST(DaemonOutputs, VmcMessagesCarryEachFramesWeightsBesideLiveLink) {
  mt::testing::OscReceiver osc;
  mt::testing::UdpReceiver livelink;
  RigOptions o;
  o.clip = babble_clip(1.0, 6);
  o.configure = [&](Config& c) {
    c.osc_enabled = true;
    c.osc_port = osc.port();
    c.livelink_enabled = true;
    c.livelink_port = livelink.port();
  };
  DaemonRig rig("osc", o);
  PublishedWeights published(rig);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.sut().wait().ok());
  const auto weights = published.frames();
  ASSERT_GT(weights.size(), 10u);
  osc.receive(weights.size() * 53);
  ASSERT_EQ(osc.messages.size(), weights.size() * 53) << "52 values and Apply a frame";
  for (std::size_t f = 0; f < weights.size(); ++f) {
    const auto* frame = &osc.messages[f * 53];
    EXPECT_EQ(frame[52].path, "/VMC/Ext/Blend/Apply");
    EXPECT_EQ(frame[17].s, "JawOpen");
    EXPECT_EQ(frame[17].f, weights[f][17]) << "frame " << f;
    EXPECT_EQ(frame[0].s, "EyeBlinkLeft");
    EXPECT_EQ(frame[0].f, weights[f][0]) << "frame " << f;
  }
  std::size_t packets = 0;
  while (livelink.receive(500)) ++packets;
  EXPECT_EQ(packets, weights.size());
  const DaemonStats st = rig.sut().stats();
  EXPECT_EQ(st.output_sent, weights.size() * 3) << "two VMC bundles and one Live Link packet";
  EXPECT_EQ(st.output_dropped, 0u);
}

TEST(DaemonOutputs, LiveLinkWithoutWeightsToSendIsRefusedNamingIt) {
  RigOptions o;
  o.configure = [](Config& c) {
    c.livelink_enabled = true;
    c.expressions = "none";
  };
  DaemonRig rig("livelink-none", o);
  const Status s = rig.start();
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error().message(), HasSubstr("output.livelink"));
  EXPECT_THAT(s.error().message(), HasSubstr("no ARKit blendshape weights"));
}

TEST(DaemonAssets, ExpressionShapesThatCannotBeReadAreRefusedNamingTheFile) {
  Config c = testing::base_config("badexpr");
  c.expressions = "/nonexistent/expressions.bin";
  auto a = load_assets(c);
  ASSERT_FALSE(a.ok());
  EXPECT_THAT(a.error().message(), HasSubstr("/nonexistent/expressions.bin"));
  EXPECT_THAT(a.error().message(), HasSubstr("model.expressions"));
  c.expressions = "";
  auto beside = load_assets(c);
  ASSERT_TRUE(beside.ok()) << beside.error().message();
  EXPECT_THAT(beside->describe(), HasSubstr("blendshapes "));
  EXPECT_THAT(beside->expressions_origin, HasSubstr("expressions.bin"));
}

TEST(DaemonAssets, ATemplateOfAnotherTopologyIsRefusedNamingIt) {
  const std::string ply = "/tmp/mt-daemon-grid-" + std::to_string(::getpid()) + ".ply";
  const std::vector<float> grid = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
  const std::vector<uint32_t> tris = {0, 1, 3, 0, 3, 2};
  ASSERT_TRUE(mesh::write_mesh(ply, grid, tris).ok());
  Config c = testing::base_config("topology");
  c.template_path = ply;

  auto sut = load_assets(c, &testing::shared_assets());

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kInvalidArgument);
  EXPECT_THAT(sut.error().message(), HasSubstr(ply));
  std::remove(ply.c_str());
}

TEST(DaemonAssets, TheSameModelFileIsNotLoadedTwice) {
  const Assets& first = testing::shared_assets();
  Config c = testing::base_config("reuse");

  auto sut = load_assets(c, &first);

  ASSERT_TRUE(sut.ok()) << sut.error().message();
  EXPECT_EQ(sut->model.get(), first.model.get());
  EXPECT_EQ(sut->template_positions, first.template_positions);
}

TEST(DaemonAssets, AMissingModelWithAFallbackRunsTheFallbackDegraded) {
  Config c = testing::base_config("fallback");
  c.model_path = "/nonexistent/model_int8.mtd";
  c.fallback = testing::kDeviceModel;

  auto sut = load_assets(c);

  ASSERT_TRUE(sut.ok()) << sut.error().message();
  EXPECT_TRUE(sut->fell_back);
  EXPECT_THAT(sut->fallback_reason, HasSubstr("/nonexistent/model_int8.mtd"));
  EXPECT_THAT(sut->describe(), HasSubstr("fallback"));
}

TEST(DaemonAssets, ErrorsNameTheModelOrTemplateFile) {
  Config missing = testing::base_config("missing");
  missing.model_path = "/nonexistent/model.pt";
  Config bad_template = testing::base_config("template");
  bad_template.template_path = "/nonexistent/face.obj";

  auto m = load_assets(missing);
  auto t = load_assets(bad_template, &testing::shared_assets());

  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.error().code(), Errc::kNotFound);
  EXPECT_THAT(m.error().message(), HasSubstr("/nonexistent/model.pt"));
  ASSERT_FALSE(t.ok());
  EXPECT_THAT(t.error().message(), HasSubstr("/nonexistent/face.obj"));
}

TEST(DaemonAssets, CheckEverythingSummarisesAGoodConfiguration) {
  Config c = testing::base_config("check");
  c.audio_source = "sim:tone:300";
  c.gpio = "sim";
  hostcommon::register_sim_gpio();  // as meshtalkd's main() does

  auto sut = check_everything(c);

  ASSERT_TRUE(sut.ok()) << sut.error().message();
  EXPECT_THAT(*sut, HasSubstr("configuration OK"));
  EXPECT_THAT(*sut, HasSubstr("6706 vertices"));
}

}  // namespace
}  // namespace mt::daemon
