// mt::runtime and mt::torchscript on the tiny models of the test_models fixture
// (tests/runtime/CMakeLists.txt): TorchScript files and the device model file made from one.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>

#include "mt/facekit/face_model.h"
#include "mt/inference/animator.h"
#include "mt/inference/gumbel.h"
#include "mt/inference/mel.h"
#include "mt/inference/model.h"
#include "mt/inference/torchscript.h"
#include "mt/sim/signal.h"

namespace mt::inference {
namespace {

using ::testing::HasSubstr;

const std::string kModels = MT_TEST_MODELS;
const std::string kFloat = kModels + "/model.pt";
const std::string kInt8 = kModels + "/model_int8.pt";
const std::string kBaseline = kModels + "/baseline.pt";

std::shared_ptr<const Model> load_or_die(const std::string& path) {
  auto m = Model::load(path);
  EXPECT_TRUE(m.ok()) << m.error().message();
  return m.ok() ? *m : nullptr;
}

// The file loaded twice: as the device loads it, and with one native step (a LoadOptions
// flag such as &LoadOptions::native_decoder) left to TorchScript, the reference it is held to.
struct NativeAndScripted {
  std::shared_ptr<const Model> native, scripted;
};
NativeAndScripted load_both(const std::string& path, bool LoadOptions::*step) {
  LoadOptions off;
  off.*step = false;
  auto scripted = Model::load(path, off);
  EXPECT_TRUE(scripted.ok()) << scripted.error().message();
  return {load_or_die(path), scripted.ok() ? *scripted : nullptr};
}

const facekit::FaceModel& face() {
  static const facekit::FaceModel f = [] {
    auto dir = facekit::find_facekit_dir("");
    EXPECT_TRUE(dir.ok());
    auto m = facekit::FaceModel::load(*dir);
    EXPECT_TRUE(m.ok()) << m.error().message();
    return std::move(*m);
  }();
  return f;
}

std::vector<float> neutral() { return {face().neutral().begin(), face().neutral().end()}; }

// Two seconds of speech-like babble: formant-filtered noise in syllables, with pauses.
std::vector<float> babble(double seconds, uint64_t seed = 3) {
  auto sig = sim::make_babble(seed);
  std::vector<float> out(static_cast<size_t>(seconds * 16000));
  sig->render(out.data(), out.size(), 16000, 1, 0);
  return out;
}

// The whole-sequence path with the same noise as the Animator: mel → audio_codes → sample →
// decode.
std::vector<float> offline(const Model& m, std::span<const float> audio,
                           std::span<const float> templ, uint64_t seed, bool argmax,
                           std::vector<int64_t>* codes_out = nullptr) {
  const int64_t t = m.meta().frames_for_samples(static_cast<int64_t>(audio.size()));
  auto codes = m.audio_codes(audio, t);
  EXPECT_TRUE(codes.ok()) << codes.error().message();
  const int h = m.meta().heads, c = m.meta().classes;
  std::vector<float> g(static_cast<size_t>(t) * h * c, 0.0f);
  if (!argmax)
    for (int64_t i = 0; i < t; ++i)
      gumbel_frame(seed, i, h, c, std::span<float>(g).subspan(static_cast<size_t>(i) * h * c));
  auto sampled = m.sample(*codes, g);
  EXPECT_TRUE(sampled.ok()) << sampled.error().message();
  if (codes_out) *codes_out = *sampled;
  auto meshes = m.decode(*sampled, templ);
  EXPECT_TRUE(meshes.ok()) << meshes.error().message();
  return *meshes;
}

struct Streamed {
  std::vector<float> meshes;
  std::vector<int64_t> codes;
  std::vector<int64_t> index, capture_ns;
};

// Streams `audio` through an Animator in blocks of random sizes (1..max_block), then finish().
Streamed stream(Animator& a, std::span<const float> audio, size_t max_block, int64_t t0_ns = 0) {
  Streamed out;
  auto sink = [&](const AnimatedFrame& f) {
    out.meshes.insert(out.meshes.end(), f.positions.begin(), f.positions.end());
    out.codes.insert(out.codes.end(), f.codes.begin(), f.codes.end());
    out.index.push_back(f.index);
    out.capture_ns.push_back(f.capture_ns);
  };
  std::mt19937 rng(7);
  size_t i = 0;
  while (i < audio.size()) {
    const size_t n = std::min(audio.size() - i, 1 + rng() % max_block);
    const int64_t ns = t0_ns == 0 ? 0 : t0_ns + static_cast<int64_t>(i) * 1'000'000'000 / 16000;
    Status st = a.push(audio.subspan(i, n), ns, sink);
    EXPECT_TRUE(st.ok()) << st.error().message();
    i += n;
  }
  Status st = a.finish(sink);
  EXPECT_TRUE(st.ok()) << st.error().message();
  return out;
}

float max_abs_diff(std::span<const float> a, std::span<const float> b) {
  EXPECT_EQ(a.size(), b.size());
  float d = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) d = std::max(d, std::abs(a[i] - b[i]));
  return d;
}

// Mean over vertices of the distance between two meshes (sequences) of the same size, mm.
double mean_vertex_diff(std::span<const float> a, std::span<const float> b) {
  EXPECT_EQ(a.size(), b.size());
  const size_t n = std::min(a.size(), b.size()) / 3;
  double sum = 0;
  for (size_t i = 0; i < 3 * n; i += 3)
    sum += std::hypot(a[i] - b[i], a[i + 1] - b[i + 1], a[i + 2] - b[i + 2]);
  return n ? sum / double(n) : 0.0;
}

// ---- noise ------------------------------------------------------------------------------

TEST(Gumbel, IsCounterBasedAndMatchesThePythonTranscription) {
  // training/tests/test_model.py::test_gumbel_noise_matches_the_cpp_runtime holds the same
  // numbers.
  std::vector<float> g(4 * 16);
  gumbel_frame(1, 0, 4, 16, g);
  EXPECT_NEAR(g[0], 0.0008429f, 1e-6);
  EXPECT_NEAR(g[1], 0.4445854f, 1e-6);
  EXPECT_NEAR(g[63], 1.6484616f, 1e-6);
  std::vector<float> g3(4 * 16);
  gumbel_frame(1, 3, 4, 16, g3);
  EXPECT_NEAR(g3[5], 0.6283937f, 1e-6);
  EXPECT_EQ(splitmix64(0), 0xE220A8397B1DCDAFull);  // the reference implementation's first output
}

TEST(Gumbel, HasTheGumbelMeanAndVariance) {
  std::vector<float> g(64 * 128);
  double sum = 0, sq = 0;
  const int n = 40;
  for (int t = 0; t < n; ++t) {
    gumbel_frame(9, t, 64, 128, g);
    for (float x : g) {
      sum += x;
      sq += double{x} * x;
    }
  }
  const double count = double{n} * g.size();
  const double mean = sum / count;
  EXPECT_NEAR(mean, 0.5772, 0.01);                      // Euler–Mascheroni
  EXPECT_NEAR(sq / count - mean * mean, 1.6449, 0.02);  // π²/6
}

// ---- loading ----------------------------------------------------------------------------

TEST(ModelLoad, FloatAndInt8ModelsLoadWithTheirMeta) {
  auto f = load_or_die(kFloat);
  auto q = load_or_die(kInt8);
  ASSERT_TRUE(f && q);
  EXPECT_FALSE(f->meta().quantized);
  EXPECT_EQ(f->engine(), "");
  EXPECT_TRUE(q->meta().quantized);
  EXPECT_EQ(q->engine(), choose_engine(quantized_engines()));
  EXPECT_EQ(f->meta().vertex_count, 6706u);
  EXPECT_EQ(f->meta().heads, 4);
  EXPECT_EQ(f->meta().classes, 16);
  EXPECT_EQ(f->meta().lookahead_frames, 10);
  EXPECT_EQ(f->meta().mel, MelSettings{});
  EXPECT_EQ(f->meta().triangles_sha256,
            "0afc8cdd697fd144414087ed8bdd156915d229a8af67eda64f2099f187b65f15");
}

TEST(ModelLoad, EngineChoicePrefersOnednnAndThisLibtorchHasOne) {
  EXPECT_EQ(choose_engine({"qnnpack", "onednn"}), "onednn");
  EXPECT_EQ(choose_engine({"qnnpack"}), "qnnpack");
  EXPECT_EQ(choose_engine({}), "");
  const auto engines = quantized_engines();
  EXPECT_THAT(engines, ::testing::Contains("onednn"));  // Debian's amd64 and arm64 builds
}

TEST(ModelLoad, AnAbsentEngineIsRefusedUnlessAFloatFallbackIsGiven) {
  LoadOptions o;
  o.engine = "fbgemm";  // not in Debian's libtorch
  auto sut = Model::load(kInt8, o);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotSupported);
  EXPECT_THAT(sut.error().message(), HasSubstr(kInt8));
  EXPECT_THAT(sut.error().message(), HasSubstr("fbgemm is not in this libtorch"));
  o.float_fallback = kFloat;
  auto fell = Model::load(kInt8, o);
  ASSERT_TRUE(fell.ok()) << fell.error().message();
  EXPECT_TRUE((*fell)->fell_back());
  EXPECT_FALSE((*fell)->meta().quantized);
}

TEST(ModelLoad, AMissingFileIsNotFoundNamingIt) {
  auto sut = Model::load("/nonexistent/model.pt");
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_THAT(sut.error().message(), HasSubstr("model file /nonexistent/model.pt does not exist"));
}

TEST(ModelLoad, AFileThatIsNotAModelIsCorrupt) {
  const auto path = std::filesystem::temp_directory_path() / "mt-runtime-garbage.pt";
  std::ofstream(path) << "this is not a zip archive";
  auto sut = Model::load(path.string());
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_THAT(sut.error().message(), HasSubstr(path.string() + ": not a TorchScript model file"));
  std::filesystem::remove(path);
}

TEST(ModelLoad, ATruncatedModelIsCorruptNotACrash) {
  const auto path = std::filesystem::temp_directory_path() / "mt-runtime-truncated.pt";
  std::filesystem::copy_file(kFloat, path, std::filesystem::copy_options::overwrite_existing);
  std::filesystem::resize_file(path, std::filesystem::file_size(path) / 2);
  auto sut = Model::load(path.string());
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_THAT(sut.error().message(), HasSubstr(path.string()));
  std::filesystem::remove(path);
}

// ---- meta.json --------------------------------------------------------------------------

nlohmann::json tiny_meta() {
  auto m = load_or_die(kFloat);
  return nlohmann::json::parse(m->meta().json);
}

TEST(ModelMeta, AnotherFormatVersionIsRefusedSayingWhichOneIsRead) {
  auto j = tiny_meta();
  j["format_version"] = 2;
  auto sut = parse_model_meta(j.dump(), "m.pt");
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kBadFormat);
  EXPECT_THAT(sut.error().message(),
              HasSubstr("m.pt: meta.json: format_version 2, this runtime reads 1"));
}

TEST(ModelMeta, MissingOrMistypedKeysAreNamed) {
  auto j = tiny_meta();
  j.erase("heads");
  EXPECT_THAT(parse_model_meta(j.dump(), "m.pt").error().message(), HasSubstr("missing key heads"));
  j = tiny_meta();
  j["topology"]["triangles_sha256"] = 5;
  EXPECT_THAT(parse_model_meta(j.dump(), "m.pt").error().message(),
              HasSubstr("topology.triangles_sha256 has the wrong type"));
  EXPECT_THAT(parse_model_meta("{not json", "m.pt").error().message(),
              HasSubstr("m.pt: meta.json is not JSON"));
}

TEST(ModelMeta, MelSettingsOtherThanTheRuntimesAreRefused) {
  auto j = tiny_meta();
  j["mel"]["window"] = "hamming";
  auto sut = parse_model_meta(j.dump(), "m.pt");
  ASSERT_FALSE(sut.ok());
  EXPECT_THAT(sut.error().message(), HasSubstr("differ from what this runtime computes"));
}

TEST(ModelMeta, InconsistentSizesAreRefused) {
  auto j = tiny_meta();
  j["masks"]["mouth"] = std::vector<float>(10, 0.5f);
  EXPECT_THAT(parse_model_meta(j.dump(), "m.pt").error().message(),
              HasSubstr("masks.mouth has 10 weights for 6706 vertices"));
  j = tiny_meta();
  j["lip_vertices"] = std::vector<int>{1, 7000};
  EXPECT_THAT(parse_model_meta(j.dump(), "m.pt").error().message(),
              HasSubstr("lip_vertices[1] 7000 is out of range [0, 6705]"));
}

TEST(ModelMeta, FrameTimingFollowsTheTrainingConvention) {
  auto m = load_or_die(kFloat);
  const ModelMeta& meta = m->meta();
  // j(t) = round(t·100/30): 0, 3, 7, 10, 13, 17, ...
  EXPECT_EQ(meta.mel_of_frame(0), 0);
  EXPECT_EQ(meta.mel_of_frame(1), 3);
  EXPECT_EQ(meta.mel_of_frame(2), 7);
  EXPECT_EQ(meta.mel_of_frame(5), 17);
  EXPECT_EQ(meta.frames_for_samples(16000), 30);
  EXPECT_EQ(meta.frames_for_mel(11), 1);  // frame 0 needs mel frame 10
  EXPECT_EQ(meta.frames_for_mel(10), 0);
}

// ---- templates --------------------------------------------------------------------------

TEST(Template, TheFaceModelsNeutralFaceFitsTheModel) {
  auto m = load_or_die(kFloat);
  EXPECT_TRUE(m->check_template(face().neutral(), face().triangles(), "neutral").ok());
}

TEST(Template, AnotherVertexCountOrTopologyIsRefusedNamingTheFile) {
  auto m = load_or_die(kFloat);
  std::vector<float> few(300, 0.0f);
  Status st = m->check_template(few, face().triangles(), "small.obj");
  ASSERT_FALSE(st.ok());
  EXPECT_THAT(st.error().message(), HasSubstr("small.obj: 100 vertices, but the model"));
  std::vector<uint32_t> tris(face().triangles().begin(), face().triangles().end());
  std::swap(tris[0], tris[1]);  // one triangle turned over
  st = m->check_template(face().neutral(), tris, "flipped.obj");
  ASSERT_FALSE(st.ok());
  EXPECT_THAT(st.error().message(), HasSubstr("flipped.obj: another topology than the model's"));
}

// ---- streaming ----------------------------------------------------------------------------

TEST(Animator, StreamingEqualsTheWholeSequencePathForTheSameSeed) {
  auto m = load_or_die(kFloat);
  ASSERT_TRUE(m);
  const auto audio = babble(2.0);
  const auto templ = neutral();
  std::vector<int64_t> want_codes;
  const auto want = offline(*m, audio, templ, 11, false, &want_codes);
  auto sut = Animator::create(m, templ, {11, false});
  ASSERT_TRUE(sut.ok()) << sut.error().message();
  const Streamed got = stream(**sut, audio, 700);
  EXPECT_EQ(got.index.size(), 60u);
  EXPECT_EQ(got.codes, want_codes);
  EXPECT_LE(max_abs_diff(got.meshes, want), 1e-3f);  // mm
}

// The context model's head loop runs natively in C++ (inference/src/context_heads.cpp) on the
// exported pack_step() weights; TorchScript's context_step is the reference it must equal.
TEST(Animator, TheNativeContextStepEqualsTheTorchScriptOne) {
  const auto [native, scripted] = load_both(kFloat, &LoadOptions::native_context);
  ASSERT_TRUE(native && scripted);
  EXPECT_TRUE(native->native_context());
  EXPECT_FALSE(scripted->native_context());
  const auto audio = babble(3.0, 12);
  auto a = Animator::create(native, neutral(), {21, false});
  auto b = Animator::create(scripted, neutral(), {21, false});
  ASSERT_TRUE(a.ok() && b.ok());
  const Streamed want = stream(**b, audio, 900);
  const Streamed sut = stream(**a, audio, 900);
  ASSERT_EQ(sut.index.size(), 90u);
  EXPECT_EQ(sut.codes, want.codes);
  EXPECT_LE(max_abs_diff(sut.meshes, want.meshes), 1e-4f);  // mm
  // And again after a reset: the native step keeps its history in place.
  const Streamed again = stream(**a, audio, 900);
  EXPECT_EQ(again.codes, want.codes);
}

// An int8 file runs the native head loop on int8 weights (a scale per row, float inputs):
// close to TorchScript's float loop on the same file, not bit-equal. A code drawn differently
// changes the heads after it and the frames after it, so agreement is measured over a
// sequence, with the noise that sampling uses.
TEST(Animator, TheInt8NativeContextStepStaysCloseToTheFloatLoop) {
  const auto [native, scripted] = load_both(kInt8, &LoadOptions::native_context);
  ASSERT_TRUE(native && scripted);
  EXPECT_TRUE(native->native_context());
  const auto audio = babble(3.0, 12);
  for (const bool argmax : {true, false}) {
    auto a = Animator::create(native, neutral(), {21, argmax});
    auto b = Animator::create(scripted, neutral(), {21, argmax});
    ASSERT_TRUE(a.ok() && b.ok());
    const Streamed want = stream(**b, audio, 900);
    const Streamed sut = stream(**a, audio, 900);
    ASSERT_EQ(sut.codes.size(), want.codes.size());
    size_t same = 0;
    for (size_t i = 0; i < sut.codes.size(); ++i) same += sut.codes[i] == want.codes[i];
    const double agree = double(same) / double(want.codes.size());
    std::cout << (argmax ? "argmax" : "sampled") << ": " << same << " of " << want.codes.size()
              << " codes equal (" << 100 * agree << " %), meshes within "
              << max_abs_diff(sut.meshes, want.meshes) << " mm\n";
    EXPECT_GE(agree, 0.9);
  }
}

TEST(Animator, BlockSizesDoNotChangeTheResult) {
  auto m = load_or_die(kFloat);
  const auto audio = babble(1.0, 5);
  auto a = Animator::create(m, neutral(), {4, false});
  ASSERT_TRUE(a.ok());
  const Streamed small = stream(**a, audio, 17);
  const Streamed big = stream(**a, audio, 4000);  // finish() reset the animator in between
  EXPECT_EQ(small.codes, big.codes);
  EXPECT_LE(max_abs_diff(small.meshes, big.meshes), 1e-5f);
}

// Frame summaries (animator.h): each frame's own samples, by tag, whatever the block sizes.
struct Summaries {
  std::vector<AnimatedFrame> frames;  // positions and codes not kept
};
Summaries summarise(Animator& a, std::span<const float> audio, std::span<const SampleTag> tags,
                    size_t block) {
  Summaries out;
  auto sink = [&](const AnimatedFrame& f) {
    AnimatedFrame copy = f;
    copy.positions = {};
    copy.codes = {};
    out.frames.push_back(copy);
  };
  for (size_t i = 0; i < audio.size();) {
    // A block never spans two tags.
    size_t n = std::min(block, audio.size() - i);
    for (size_t k = 1; k < n; ++k)
      if (tags[i + k] != tags[i]) {
        n = k;
        break;
      }
    Status st = a.push(audio.subspan(i, n), 0, tags[i], sink);
    EXPECT_TRUE(st.ok()) << st.error().message();
    i += n;
  }
  Status st = a.finish(sink);
  EXPECT_TRUE(st.ok()) << st.error().message();
  return out;
}

TEST(Animator, EachFrameSummarisesItsOwnSamplesByTag) {
  auto m = load_or_die(kFloat);
  auto a = Animator::create(m, neutral(), {1, true});
  ASSERT_TRUE(a.ok());
  const int64_t rate = 16000, fps = 30;
  // 1 s: real audio of amplitude 0.5 (a square wave: RMS 0.5), then 0.2 s muted silence, then
  // 0.1 s of gap silence from sample 19200, then real audio again.
  const size_t n = 24000;
  std::vector<float> audio(n);
  std::vector<SampleTag> tags(n, SampleTag::kReal);
  for (size_t i = 0; i < n; ++i) audio[i] = (i % 2 == 0) ? 0.5f : -0.5f;
  for (size_t i = 16000; i < 19200; ++i) audio[i] = 0.0f, tags[i] = SampleTag::kMuted;
  for (size_t i = 19200; i < 20800; ++i) audio[i] = 0.0f, tags[i] = SampleTag::kGap;
  const int64_t ahead = (*a)->latency_samples();
  for (size_t block : {size_t{1}, size_t{160}, size_t{777}, n}) {
    SCOPED_TRACE("blocks of " + std::to_string(block));
    const Summaries got = summarise(**a, audio, tags, block);
    ASSERT_EQ(got.frames.size(), static_cast<size_t>(n * fps / rate));
    uint64_t total = 0;
    for (const AnimatedFrame& f : got.frames) {
      const int64_t t = f.index;
      // The frame's own samples: s with ⌊s·fps/rate⌋ = t.
      const int64_t from = (t * rate + fps - 1) / fps, to = ((t + 1) * rate + fps - 1) / fps;
      uint32_t muted = 0, gap = 0;
      for (int64_t s = from; s < to; ++s) {
        muted += tags[static_cast<size_t>(s)] == SampleTag::kMuted;
        gap += tags[static_cast<size_t>(s)] == SampleTag::kGap;
      }
      ASSERT_EQ(f.samples, static_cast<uint32_t>(to - from)) << "frame " << t;
      EXPECT_EQ(f.muted_samples, muted) << "frame " << t;
      EXPECT_EQ(f.gap_samples, gap) << "frame " << t;
      const double rms = std::sqrt(0.25 * static_cast<double>(f.samples - muted - gap) / f.samples);
      EXPECT_NEAR(f.rms, rms, 1e-6) << "frame " << t;
      const int64_t centre = t * rate / fps;
      EXPECT_EQ(f.gap_ahead, centre < 20800 && centre + ahead > 19200) << "frame " << t;
      EXPECT_EQ(f.at_start, centre < ahead) << "frame " << t;
      total += f.samples;
    }
    EXPECT_EQ(total, n);
  }
}

TEST(Animator, AResetForgetsTheGapsOfTheUtteranceBefore) {
  auto m = load_or_die(kFloat);
  auto a = Animator::create(m, neutral(), {1, true});
  ASSERT_TRUE(a.ok());
  std::vector<AnimatedFrame> frames;
  auto sink = [&](const AnimatedFrame& f) { frames.push_back(f); };
  const std::vector<float> silence(8000, 0.0f);
  ASSERT_TRUE((*a)->push(silence, 0, SampleTag::kGap, sink).ok());
  (*a)->reset();  // the gap belonged to the utterance before
  frames.clear();
  ASSERT_TRUE((*a)->push(silence, 0, sink).ok());
  ASSERT_TRUE((*a)->finish(sink).ok());
  ASSERT_EQ(frames.size(), 15u);
  for (const AnimatedFrame& f : frames) {
    EXPECT_FALSE(f.gap_ahead) << "frame " << f.index;
    EXPECT_EQ(f.gap_samples, 0u) << "frame " << f.index;
    // Every frame emitted, finish()'s too, had all its samples pushed: 533 or 534.
    EXPECT_GE(f.samples, 533u) << "frame " << f.index;
  }
}

TEST(Animator, ArgmaxIsDeterministicAndSeedsChangeTheSample) {
  auto m = load_or_die(kFloat);
  const auto audio = babble(2.0, 8);
  auto a = Animator::create(m, neutral(), {1, true});
  ASSERT_TRUE(a.ok());
  const Streamed argmax1 = stream(**a, audio, 1000);
  (*a)->set_options({2, true});
  const Streamed argmax2 = stream(**a, audio, 1000);
  EXPECT_EQ(argmax1.codes, argmax2.codes);
  (*a)->set_options({1, false});
  const Streamed s1 = stream(**a, audio, 1000);
  (*a)->set_options({2, false});
  const Streamed s2 = stream(**a, audio, 1000);
  EXPECT_NE(s1.codes, s2.codes);
}

TEST(Animator, TheFirstFrameComesAfterTheLookAheadAndCarriesItsCaptureTime) {
  auto m = load_or_die(kFloat);
  auto a = Animator::create(m, neutral());
  ASSERT_TRUE(a.ok());
  EXPECT_EQ((*a)->latency_samples(), 2000);  // 100 ms look-ahead + 25 ms half window
  std::vector<AnimatedFrame> got;
  std::vector<int64_t> times;
  auto sink = [&](const AnimatedFrame& f) {
    got.push_back(f);
    times.push_back(f.capture_ns);
  };
  const auto audio = babble(1.0);
  const int64_t t0 = 5'000'000'000;
  ASSERT_TRUE((*a)->push(std::span(audio).first(1999), t0, sink).ok());
  EXPECT_TRUE(got.empty());
  ASSERT_TRUE((*a)->push(std::span(audio).subspan(1999, 1), t0 + 1999 * 62500, sink).ok());
  ASSERT_EQ(got.size(), 1u);
  ASSERT_TRUE((*a)->push(std::span(audio).subspan(2000), t0 + 2000 * 62500, sink).ok());
  // 16000 samples: frames 0 .. 26 are complete (frame 26 needs mel 87 + 10, whose window
  // ends at sample 160 * 97 + 400 = 15920).
  ASSERT_EQ(times.size(), 27u);
  for (size_t t = 0; t < times.size(); ++t)
    EXPECT_NEAR(times[t], t0 + static_cast<int64_t>(t) * 1'000'000'000 / 30, 62'500)  // 1 sample
        << "frame " << t;
}

TEST(Animator, ResetStartsANewUtteranceAsAFreshAnimatorWould) {
  auto m = load_or_die(kFloat);
  const auto audio = babble(1.0, 2);
  auto fresh = Animator::create(m, neutral(), {3, false});
  auto used = Animator::create(m, neutral(), {3, false});
  ASSERT_TRUE(fresh.ok() && used.ok());
  const auto noise = babble(0.7, 9);
  ASSERT_TRUE((*used)->push(noise, 0, [](const AnimatedFrame&) {}).ok());
  (*used)->reset();
  EXPECT_EQ((*used)->frames_emitted(), 0);
  const Streamed a = stream(**fresh, audio, 500);
  const Streamed b = stream(**used, audio, 500);
  EXPECT_EQ(a.codes, b.codes);
  EXPECT_LE(max_abs_diff(a.meshes, b.meshes), 1e-5f);
}

TEST(Animator, ANonFiniteSampleIsRefusedNamingItsIndex) {
  auto m = load_or_die(kFloat);
  auto a = Animator::create(m, neutral());
  ASSERT_TRUE(a.ok());
  std::vector<float> block(100, 0.0f);
  block[42] = std::nanf("");
  Status st = (*a)->push(block, 0, [](const AnimatedFrame&) {});
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.code(), Errc::kInvalidArgument);
  EXPECT_THAT(st.error().message(), HasSubstr("audio sample 42"));
  EXPECT_EQ((*a)->samples_pushed(), 0);
}

TEST(Animator, EmptyAndAllSilentAudioGiveSensibleOutput) {
  auto m = load_or_die(kFloat);
  auto a = Animator::create(m, neutral(), {1, true});
  ASSERT_TRUE(a.ok());
  const Streamed none = stream(**a, {}, 100);
  EXPECT_TRUE(none.index.empty());
  const std::vector<float> silence(16000, 0.0f);
  const Streamed quiet = stream(**a, silence, 1600);
  ASSERT_EQ(quiet.index.size(), 30u);
  for (float x : quiet.meshes) ASSERT_TRUE(std::isfinite(x));
  // The face stays a face: every vertex within 2 cm of the neutral one.
  const auto n = neutral();
  for (size_t f = 0; f < 30; ++f)
    EXPECT_LE(max_abs_diff(std::span(quiet.meshes).subspan(f * n.size(), n.size()), n), 20.0f);
}

TEST(Animator, AWrongSizedTemplateIsRefused) {
  auto m = load_or_die(kFloat);
  std::vector<float> few(30, 0.0f);
  auto sut = Animator::create(m, few);
  ASSERT_FALSE(sut.ok());
  EXPECT_THAT(sut.error().message(), HasSubstr("template has 10 vertices"));
}

TEST(Animator, Int8StreamingStaysCloseToFloat) {
  auto f = load_or_die(kFloat);
  auto q = load_or_die(kInt8);
  const auto audio = babble(2.0, 4);
  // Same codes through both decoders (argmax codes of the float model), as quantcheck does.
  std::vector<int64_t> codes;
  (void)offline(*f, audio, neutral(), 1, true, &codes);
  auto mf = f->decode(codes, neutral());
  auto mq = q->decode(codes, neutral());
  ASSERT_TRUE(mf.ok() && mq.ok());
  EXPECT_LE(mean_vertex_diff(*mf, *mq), 0.1);  // mm (issue 5)
  // And the int8 model streams.
  auto a = Animator::create(q, neutral(), {1, false});
  ASSERT_TRUE(a.ok()) << a.error().message();
  EXPECT_EQ(stream(**a, audio, 800).index.size(), 60u);
}

// An int8 file runs the decoder's step natively (inference/src/native_decoder.cpp) on its own
// qint8 weights; TorchScript's decode on the same file (whose oneDNN layers quantize their
// inputs too, differently) is the reference.
TEST(Animator, TheInt8NativeDecoderStaysCloseToTheTorchScriptOne) {
  const auto [native, scripted] = load_both(kInt8, &LoadOptions::native_decoder);
  ASSERT_TRUE(native && scripted);
  EXPECT_TRUE(native->native_decoder());
  EXPECT_FALSE(scripted->native_decoder());
  EXPECT_FALSE(load_or_die(kFloat)->native_decoder());  // float files: TorchScript
  const auto audio = babble(2.0, 5);
  std::vector<int64_t> codes;
  (void)offline(*native, audio, neutral(), 3, false, &codes);
  auto want = scripted->decode(codes, neutral());
  auto got = native->decode(codes, neutral());
  ASSERT_TRUE(want.ok() && got.ok());
  const double mean = mean_vertex_diff(*got, *want);
  std::cout << "native vs TorchScript int8 decoder: mean " << mean << " mm, max "
            << max_abs_diff(*got, *want) << " mm\n";
  EXPECT_LE(mean, 0.05);
  // A code out of range is refused, not read past the weights.
  std::vector<int64_t> bad = codes;
  bad[3] = 128;
  auto refused = native->decode(bad, neutral());
  ASSERT_FALSE(refused.ok());
  EXPECT_THAT(refused.error().message(), HasSubstr("code 128"));
  // The Animator's decoder equals decode() on the codes it drew (its codes are not those of
  // the whole-sequence path: int8 audio encoders quantize a frame's input, not a sequence's).
  auto a = Animator::create(native, neutral(), {3, false});
  ASSERT_TRUE(a.ok()) << a.error().message();
  const Streamed streamed = stream(**a, audio, 800);
  auto redone = native->decode(streamed.codes, neutral());
  ASSERT_TRUE(redone.ok());
  EXPECT_LE(max_abs_diff(streamed.meshes, *redone), 1e-4f);
}

// An int8 file runs the audio encoder's streaming step natively (native_audio.cpp) on its own
// qint8 weights, quantizing each layer's input as TorchScript's audio_push does.
TEST(Animator, TheInt8NativeAudioStepStaysCloseToTheTorchScriptOne) {
  const auto [native, scripted] = load_both(kInt8, &LoadOptions::native_audio);
  ASSERT_TRUE(native && scripted);
  EXPECT_TRUE(native->native_audio());
  EXPECT_FALSE(scripted->native_audio());
  EXPECT_FALSE(load_or_die(kFloat)->native_audio());
  const auto audio = babble(3.0, 6);
  auto a = Animator::create(native, neutral(), {8, true});
  auto b = Animator::create(scripted, neutral(), {8, true});
  ASSERT_TRUE(a.ok() && b.ok());
  const Streamed want = stream(**b, audio, 900);
  const Streamed sut = stream(**a, audio, 900);
  ASSERT_EQ(sut.codes.size(), want.codes.size());
  size_t same = 0;
  for (size_t i = 0; i < sut.codes.size(); ++i) same += sut.codes[i] == want.codes[i];
  std::cout << "native vs TorchScript int8 audio encoder: " << same << " of " << want.codes.size()
            << " argmax codes equal, meshes within " << max_abs_diff(sut.meshes, want.meshes)
            << " mm\n";
  EXPECT_GE(double(same) / double(want.codes.size()), 0.9);
  // Not trivially: the audio changes the codes (silence draws others).
  const Streamed quiet = stream(**a, std::vector<float>(audio.size(), 0.0f), 900);
  EXPECT_NE(quiet.codes, sut.codes);
}

// ---- device model files ----------------------------------------------------------------

// The tiny int8 model as a device model file, written once per process.
const std::string& device_file() {
  static const std::string path = [] {
    const std::string p = testing::TempDir() + "/runtime_test_model_int8.mtd";
    const Status s = write_device_model(kInt8, p);
    EXPECT_TRUE(s.ok()) << s.error().message();
    return p;
  }();
  return path;
}

TEST(DeviceModel, StreamsExactlyAsTheInt8TorchScriptFileItCameFrom) {
  const auto pt = load_or_die(kInt8);
  const auto dev = load_or_die(device_file());
  ASSERT_TRUE(pt && dev);
  EXPECT_EQ(dev->engine(), "native");
  EXPECT_TRUE(dev->native_audio() && dev->native_context() && dev->native_decoder());
  EXPECT_EQ(dev->meta().json, pt->meta().json);
  const auto audio = babble(2.0, 11);
  auto a = Animator::create(pt, neutral(), {5, false});
  auto b = Animator::create(dev, neutral(), {5, false});
  ASSERT_TRUE(a.ok() && b.ok());
  const Streamed want = stream(**a, audio, 700);
  const Streamed got = stream(**b, audio, 700);
  ASSERT_GT(want.index.size(), 30u);
  EXPECT_EQ(got.codes, want.codes);
  EXPECT_EQ(got.meshes, want.meshes);  // the same weights and kernels: bit for bit
  // sample() and decode() are loops over the same steps and run on a device file too.
  std::vector<int64_t> codes(want.codes.begin(), want.codes.begin() + 10 * pt->meta().heads);
  auto d1 = pt->decode(codes, neutral());
  auto d2 = dev->decode(codes, neutral());
  ASSERT_TRUE(d1.ok() && d2.ok()) << d2.error().message();
  EXPECT_EQ(*d1, *d2);
}

TEST(DeviceModel, OnlyAnAllInt8MeshTalkFileBecomesOne) {
  const std::string out = testing::TempDir() + "/runtime_test_refused.mtd";
  for (const std::string& src : {kFloat, kBaseline}) {
    const Status s = write_device_model(src, out);
    ASSERT_FALSE(s.ok()) << src;
    EXPECT_EQ(s.error().code(), Errc::kNotSupported);
    EXPECT_THAT(s.error().message(), HasSubstr(src));
  }
  EXPECT_FALSE(std::filesystem::exists(out));
}

TEST(DeviceModel, ADamagedFileIsRefusedAsAWholeNamingIt) {
  std::ifstream in(device_file(), std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ASSERT_GT(bytes.size(), 100000u);
  const std::string path = testing::TempDir() + "/runtime_test_damaged.mtd";
  auto write = [&](const std::string& b) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << b;
  };
  std::string flipped = bytes;
  flipped[flipped.size() / 2] ^= 0x10;  // one weight
  write(flipped);
  auto m = Model::load(path);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.error().code(), Errc::kCorrupt);
  EXPECT_THAT(m.error().message(), HasSubstr(path));
  EXPECT_THAT(m.error().message(), HasSubstr("checksum"));
  for (size_t keep : {bytes.size() - 1, bytes.size() / 3, size_t{40}, size_t{9}}) {
    write(bytes.substr(0, keep));
    auto t = Model::load(path);
    ASSERT_FALSE(t.ok()) << keep;
    EXPECT_TRUE(t.error().code() == Errc::kCorrupt || t.error().code() == Errc::kBadFormat)
        << t.error().message();
    EXPECT_THAT(t.error().message(), HasSubstr(path));
  }
  std::filesystem::remove(path);
}

TEST(DeviceModel, RefusesWhatOnlyTorchScriptHasAndAnEngine) {
  const auto dev = load_or_die(device_file());
  ASSERT_TRUE(dev);
  const auto audio = babble(0.5);
  auto codes = dev->audio_codes(audio, 10);
  ASSERT_FALSE(codes.ok());
  EXPECT_EQ(codes.error().code(), Errc::kNotSupported);
  EXPECT_THAT(codes.error().message(), HasSubstr("TorchScript file it was made from"));
  LoadOptions engine;
  engine.engine = "onednn";
  auto m = Model::load(device_file(), engine);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.error().code(), Errc::kInvalidArgument);
  EXPECT_THAT(m.error().message(), HasSubstr("native int8 kernels"));
}

TEST(Animator, TheRegressionBaselineStreamsToo) {
  auto b = load_or_die(kBaseline);
  ASSERT_TRUE(b);
  EXPECT_EQ(b->meta().kind, ModelKind::kRegressionBaseline);
  const auto audio = babble(1.0);
  auto a = Animator::create(b, neutral());
  ASSERT_TRUE(a.ok()) << a.error().message();
  const Streamed got = stream(**a, audio, 900);
  EXPECT_EQ(got.index.size(), 30u);
  EXPECT_TRUE(got.codes.empty());
  auto want = b->baseline_animate(audio, neutral(), 30);
  ASSERT_TRUE(want.ok()) << want.error().message();
  EXPECT_LE(max_abs_diff(got.meshes, *want), 1e-3f);
}

}  // namespace
}  // namespace mt::inference
