// The model commands of `meshtalk` (animate, retarget, dub, eval, quantcheck, bench) on the
// tiny models of the test_models fixture, run as subprocesses.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "../support/subprocess.h"
#include "mt/facekit/face_model.h"
#include "mt/inference/mel.h"
#include "mt/inference/model.h"
#include "mt/mesh/mesh_io.h"
#include "mt/sim/wav_file.h"
#include "mt/talker/dataset.h"

namespace mt::inference {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using mt::testing::Outcome;

const std::string kModels = MT_TEST_MODELS;
const std::string kFloat = kModels + "/model.pt";
const std::string kInt8 = kModels + "/model_int8.pt";
const std::string kBaseline = kModels + "/baseline.pt";
const std::string kTest = kModels + "/dataset/test";

Outcome meshtalk(const std::vector<std::string>& args) {
  return mt::testing::run_program(MESHTALK_LAB_BIN, args, std::chrono::seconds(300));
}

nlohmann::json parse(const std::string& s) {
  try {
    return nlohmann::json::parse(s);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not JSON: " << s;
    return {};
  }
}

fs::path scratch(const std::string& tag) {
  const fs::path p = fs::temp_directory_path() / ("mt-rtcli-" + tag + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p;
}

size_t count_files(const fs::path& dir, const std::string& ext) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.path().extension() == ext;
  return n;
}

const facekit::FaceModel& face() {
  static const facekit::FaceModel f = [] {
    auto m = facekit::FaceModel::load(*facekit::find_facekit_dir(""));
    EXPECT_TRUE(m.ok());
    return std::move(*m);
  }();
  return f;
}

// The first test sequence's person: neutral face and ground-truth meshes, written to files.
struct TestSequence {
  std::string audio;
  std::vector<float> templ, truth;
  uint32_t frames = 0;
};

TestSequence first_test_sequence(const fs::path& dir) {
  TestSequence s;
  auto seq = talker::read_sequence(kTest + "/seq_000000");
  EXPECT_TRUE(seq.ok()) << seq.error().message();
  s.audio = seq->audio_path;
  s.frames = seq->frames;
  const size_t stride = size_t{face().vertex_count()} * 3;
  s.templ.resize(stride);
  EXPECT_TRUE(face().identity_face(seq->identity, s.templ).ok());
  s.truth.resize(stride * s.frames);
  fs::create_directories(dir / "truth");
  for (uint32_t f = 0; f < s.frames; ++f) {
    auto out = std::span(s.truth).subspan(f * stride, stride);
    EXPECT_TRUE(face().apply_expression(
        s.templ, std::span(seq->weights).subspan(size_t{f} * seq->channels, seq->channels), out).ok());
    char name[32];
    std::snprintf(name, sizeof name, "frame_%06u.ply", f);
    EXPECT_TRUE(mesh::write_mesh((dir / "truth" / name).string(), out, face().triangles()).ok());
  }
  EXPECT_TRUE(mesh::write_mesh((dir / "person.obj").string(), s.templ, face().triangles()).ok());
  return s;
}

std::vector<float> read_folder(const fs::path& dir, size_t frames) {
  std::vector<float> out;
  for (size_t f = 0; f < frames; ++f) {
    char name[32];
    std::snprintf(name, sizeof name, "frame_%06zu.ply", f);
    auto m = mesh::read_mesh((dir / name).string());
    EXPECT_TRUE(m.ok()) << (dir / name);
    if (m.ok()) out.insert(out.end(), m->positions.begin(), m->positions.end());
  }
  return out;
}

double mean_vertex_error(std::span<const float> a, std::span<const float> b) {
  double s = 0;
  for (size_t i = 0; i + 2 < a.size(); i += 3)
    s += std::sqrt(std::pow(a[i] - b[i], 2) + std::pow(a[i + 1] - b[i + 1], 2) +
                   std::pow(a[i + 2] - b[i + 2], 2));
  return s / static_cast<double>(a.size() / 3);
}

// ---- animate --------------------------------------------------------------------------

TEST(MeshtalkAnimate, AStereo44kWavGivesOneMeshPerThirtiethOfASecond) {
  const fs::path dir = scratch("animate");
  fs::create_directories(dir);
  auto voice = sim::read_audio_file("/usr/share/sounds/alsa/Front_Center.wav");  // 48 kHz mono
  ASSERT_TRUE(voice.ok());
  auto mono = sim::convert_clip(*voice, 44100, 1);
  ASSERT_TRUE(mono.ok()) << mono.error().message();
  sim::AudioClip stereo_clip{44100, 2, {}};
  for (float x : mono->samples) stereo_clip.samples.insert(stereo_clip.samples.end(), {x, 0.5f * x});
  const sim::AudioClip* stereo = &stereo_clip;
  ASSERT_TRUE(sim::write_wav((dir / "in.wav").string(), *stereo, sim::WavEncoding::kPcm24).ok());
  const double seconds = static_cast<double>(stereo->frames()) / 44100.0;

  const Outcome sut = meshtalk({"animate", "--model", kInt8, "--audio", (dir / "in.wav").string(),
                                "--out", (dir / "out").string(), "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto j = parse(sut.out);
  const auto want = static_cast<size_t>(std::floor(seconds * 30 + 1e-9));
  EXPECT_NEAR(j["frames"].get<double>(), want, 1);
  EXPECT_EQ(count_files(dir / "out", ".ply"), j["frames"].get<size_t>());
  auto mesh = mesh::read_mesh((dir / "out" / "frame_000000.ply").string());
  ASSERT_TRUE(mesh.ok());
  EXPECT_EQ(mesh->positions.size(), size_t{6706} * 3);
  EXPECT_EQ(mesh->triangles.size(), face().triangles().size());
  fs::remove_all(dir);
}

TEST(MeshtalkAnimate, WritesAVideoWithTheSound) {
  const fs::path dir = scratch("video");
  const Outcome sut = meshtalk({"animate", "--model", kInt8, "--audio",
                                "/usr/share/sounds/alsa/Front_Center.wav", "--out",
                                (dir / "out").string(), "--video", (dir / "a.mp4").string(),
                                "--argmax", "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(parse(sut.out)["video"], (dir / "a.mp4").string());  // stdout: the JSON line only
  ASSERT_TRUE(fs::exists(dir / "a.mp4"));
  EXPECT_GT(fs::file_size(dir / "a.mp4"), 10000u);
  fs::remove_all(dir);
}

// --mouth: the opening of the written meshes, plotted against the sound (issue 7's check on
// real speech); the CSV holds the numbers the summary is computed from.
TEST(MeshtalkAnimate, PlotsTheMouthsOpeningAgainstTheLoudness) {
  const fs::path dir = scratch("mouth");
  const std::string svg = (dir / "mouth.svg").string();
  const Outcome sut = meshtalk({"animate", "--model", kInt8, "--audio",
                                "/usr/share/sounds/alsa/Front_Center.wav", "--out",
                                (dir / "out").string(), "--mouth", svg, "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto j = parse(sut.out);
  const auto& m = j["mouth"];
  EXPECT_EQ(m["plot"], svg);
  EXPECT_EQ(m["csv"], (dir / "mouth.csv").string());
  const int64_t frames = j["frames"].get<int64_t>();
  // Front_Center.wav: about 0.5 s of words between silences.
  EXPECT_GT(m["speech_frames"].get<int64_t>(), 5);
  EXPECT_GT(m["silence_frames"].get<int64_t>(), 5);
  EXPECT_LE(m["speech_frames"].get<int64_t>() + m["silence_frames"].get<int64_t>(), frames);
  // The CSV: a header and one line per frame, its openings those of the written meshes.
  std::ifstream csv(m["csv"].get<std::string>());
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "frame,time_s,mouth_mm,loudness_db");
  std::vector<double> opening;
  while (std::getline(csv, line)) opening.push_back(std::stod(line.substr(line.find(',', line.find(',') + 1) + 1)));
  ASSERT_EQ(static_cast<int64_t>(opening.size()), frames);
  auto mesh = mesh::read_mesh((dir / "out" / "frame_000010.ply").string());
  ASSERT_TRUE(mesh.ok());
  const auto& lm = face().landmarks();
  const float* up = &mesh->positions[size_t{lm[62]} * 3];
  const float* lo = &mesh->positions[size_t{lm[66]} * 3];
  EXPECT_NEAR(opening[10], std::hypot(up[0] - lo[0], up[1] - lo[1], up[2] - lo[2]), 1e-3);
  // The SVG: both series, one point per frame.
  std::ifstream in(svg);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  for (const char* id : {"id=\"mouth\"", "id=\"loudness\""}) {
    const size_t at = text.find(id);
    ASSERT_NE(at, std::string::npos) << id;
    const size_t from = text.find("points=\"", at) + 8, to = text.find('"', from);
    EXPECT_EQ(std::count(text.begin() + static_cast<long>(from), text.begin() + static_cast<long>(to), ',') , frames) << id;
  }
  // A plot that cannot be written is an error naming it.
  const Outcome bad = meshtalk({"animate", "--model", kInt8, "--audio",
                                "/usr/share/sounds/alsa/Front_Center.wav", "--out",
                                (dir / "out2").string(), "--mouth", "/nonexistent/dir/m.svg"});
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_THAT(bad.err, HasSubstr("/nonexistent/dir/m.svg"));
  fs::remove_all(dir);
}

// The shipped default model (models/, issue 7) on real speech no one here made: its mouth is
// open while the words are spoken and closed in the silences around them, and its opening
// follows the loudness. The numbers of models/MODEL.md come from the same command.
TEST(MeshtalkAnimate, TheShippedModelOpensTheMouthInWordsAndClosesItInSilences) {
  const std::string model = std::string(MT_SHIPPED_MODELS) + "/model_int8.pt";
  ASSERT_TRUE(fs::exists(model)) << model << ": the shipped model is missing";
  for (const char* name : {"Front_Center", "Front_Left", "Rear_Right"}) {
    const fs::path dir = scratch(std::string("shipped-") + name);
    const Outcome sut = meshtalk({"animate", "--model", model, "--audio",
                                  std::string("/usr/share/sounds/alsa/") + name + ".wav",
                                  "--out", (dir / "out").string(), "--mouth",
                                  (dir / "mouth.svg").string(), "--json"});
    ASSERT_EQ(sut.exit_code, 0) << sut.err;
    const auto m = parse(sut.out)["mouth"];
    SCOPED_TRACE(std::string(name) + ": " + m.dump());
    // Measured (models/MODEL.md): open 5.5-7.7 mm in the words, 1.9-2.5 mm in the silences,
    // correlation with the loudness 0.55-0.61.
    EXPECT_GT(m["open_speech_mm"].get<double>(), m["open_silence_mm"].get<double>() + 2.0);
    EXPECT_LT(m["open_silence_mm"].get<double>(), 3.0);
    EXPECT_GT(m["correlation"].get<double>(), 0.4);
    fs::remove_all(dir);
  }
}

// The device model file meshtalkd runs (models/model_int8.mtd, committed) is the shipped
// TorchScript file's, byte for byte: a retrained .pt without a new .mtd fails here.
TEST(MeshtalkModel, TheShippedDeviceModelIsTheShippedTorchScriptFilesOwn) {
  const std::string pt = std::string(MT_SHIPPED_MODELS) + "/model_int8.pt";
  const std::string mtd = std::string(MT_SHIPPED_MODELS) + "/model_int8.mtd";
  ASSERT_TRUE(fs::exists(mtd)) << mtd << ": the shipped device model file is missing";
  const fs::path dir = scratch("device");
  fs::create_directories(dir);
  const std::string out = (dir / "model_int8.mtd").string();
  const Outcome sut = meshtalk({"model", "device", pt, "--out", out, "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto j = parse(sut.out);
  EXPECT_EQ(j["vertices"], 6706);
  auto bytes = [](const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  };
  EXPECT_TRUE(bytes(out) == bytes(mtd))
      << mtd << " is not " << pt << "'s: remake it with `meshtalk-lab model device " << pt
      << " --out " << mtd << "` (scripts/ship-model.sh does)";
  fs::remove_all(dir);
}

TEST(MeshtalkModel, DeviceRefusesAFloatFileAndAMissingOneNamingThem) {
  const fs::path dir = scratch("device-bad");
  fs::create_directories(dir);
  const std::string out = (dir / "m.mtd").string();
  const Outcome f = meshtalk({"model", "device", kFloat, "--out", out, "--json"});
  EXPECT_EQ(f.exit_code, 1);
  EXPECT_THAT(f.err, HasSubstr(kFloat + ": not an int8 MeshTalk model"));
  EXPECT_EQ(parse(f.out)["code"], "not_supported");
  const Outcome m = meshtalk({"model", "device", "/nonexistent/m.pt", "--out", out});
  EXPECT_EQ(m.exit_code, 1);
  EXPECT_THAT(m.err, HasSubstr("/nonexistent/m.pt"));
  const Outcome u = meshtalk({"model", "device", kInt8});
  EXPECT_EQ(u.exit_code, 2);
  EXPECT_THAT(u.err, HasSubstr("--out"));
  EXPECT_FALSE(fs::exists(out));
  fs::remove_all(dir);
}

TEST(MeshtalkAnimate, AllSilentAudioGivesACalmFaceAndEmptyAudioAClearError) {
  const fs::path dir = scratch("silent");
  fs::create_directories(dir);
  sim::AudioClip silent{16000, 1, std::vector<float>(16000, 0.0f)};
  ASSERT_TRUE(sim::write_wav((dir / "silent.wav").string(), silent).ok());
  sim::AudioClip empty{16000, 1, {}};
  ASSERT_TRUE(sim::write_wav((dir / "empty.wav").string(), empty).ok());

  const Outcome quiet = meshtalk({"animate", "--model", kFloat, "--audio",
                                  (dir / "silent.wav").string(), "--out", (dir / "q").string(),
                                  "--json"});
  ASSERT_EQ(quiet.exit_code, 0) << quiet.err;
  EXPECT_EQ(parse(quiet.out)["frames"], 30);
  const Outcome none = meshtalk({"animate", "--model", kFloat, "--audio",
                                 (dir / "empty.wav").string(), "--out", (dir / "e").string()});
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_THAT(none.err, HasSubstr((dir / "empty.wav").string()));
  EXPECT_THAT(none.err, HasSubstr("empty"));
  fs::remove_all(dir);
}

TEST(MeshtalkAnimate, BadInputsFailNamingTheFile) {
  const fs::path dir = scratch("bad");
  fs::create_directories(dir);
  std::ofstream(dir / "noise.wav") << "RIFF but not really a wave file";
  std::ofstream(dir / "broken.pt") << "not a model";
  std::vector<float> tri = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  std::vector<uint32_t> one = {0, 1, 2};
  ASSERT_TRUE(mesh::write_mesh((dir / "small.obj").string(), tri, one).ok());
  const std::string wav = "/usr/share/sounds/alsa/Front_Center.wav";
  const std::string out = (dir / "out").string();

  const Outcome missing = meshtalk({"animate", "--model", "/nonexistent.pt", "--audio", wav, "--out", out});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_THAT(missing.err, HasSubstr("model file /nonexistent.pt does not exist"));
  const Outcome corrupt = meshtalk({"animate", "--model", (dir / "broken.pt").string(), "--audio", wav, "--out", out});
  EXPECT_EQ(corrupt.exit_code, 1);
  EXPECT_THAT(corrupt.err, HasSubstr("broken.pt: not a TorchScript model file"));
  const Outcome topo = meshtalk({"animate", "--model", kFloat, "--audio", wav, "--template",
                                 (dir / "small.obj").string(), "--out", out});
  EXPECT_EQ(topo.exit_code, 1);
  EXPECT_THAT(topo.err, HasSubstr("small.obj: 3 vertices, but the model"));
  const Outcome badwav = meshtalk({"animate", "--model", kFloat, "--audio", (dir / "noise.wav").string(), "--out", out});
  EXPECT_EQ(badwav.exit_code, 1);
  EXPECT_THAT(badwav.err, HasSubstr("noise.wav"));
  fs::remove_all(dir);
}

// ---- eval and quantcheck ----------------------------------------------------------------

TEST(MeshtalkEval, AgreesWithThePythonEvaluationWithinOnePercent) {
  // eval.json: `python -m training.eval --model model.pt --data dataset/test --baseline ...`,
  // written by the recipe that made the test models.
  std::ifstream in(kModels + "/eval.json");
  ASSERT_TRUE(in.good());
  const auto python = nlohmann::json::parse(in);
  const Outcome sut = meshtalk({"eval", "--model", kFloat, "--data", kTest, "--baseline", kBaseline, "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto cpp = parse(sut.out);
  for (const char* key : {"lip_error_mm", "vertex_error_mm", "upper_face_std_ratio", "perplexity"}) {
    ASSERT_TRUE(cpp[key].is_number()) << key;
    EXPECT_NEAR(cpp[key].get<double>(), python[key].get<double>(), 0.01 * python[key].get<double>())
        << key;
  }
  EXPECT_TRUE(cpp.contains("blink_rate_ratio"));
  for (const char* mode : {"argmax", "reconstruction", "regression_baseline"})
    EXPECT_NEAR(cpp["modes"][mode]["lip_error_mm"].get<double>(),
                python["modes"][mode]["lip_error_mm"].get<double>(),
                0.01 * python["modes"][mode]["lip_error_mm"].get<double>())
        << mode;
  EXPECT_EQ(cpp["modes"]["sampling"]["seeds"].size(), 5u);
}

TEST(MeshtalkEval, TheLipErrorPerVoiceAndPerEngineAddsUpToTheWholeSplits) {
  const Outcome sut = meshtalk({"eval", "--model", kFloat, "--data", kTest, "--baseline", kBaseline,
                                "--seeds", "2", "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto j = parse(sut.out);
  for (const char* groups : {"voices", "engines"}) {
    ASSERT_TRUE(j[groups].is_object()) << groups;
    ASSERT_FALSE(j[groups].empty()) << groups;
    int64_t sequences = 0, frames = 0;
    double lip = 0, rec = 0, reg = 0;
    for (const auto& [name, v] : j[groups].items()) {
      if (std::string(groups) == "voices") {
        EXPECT_EQ(name.rfind("test-", 0), 0u) << name << ": a test split speaks in test voices";
      } else {
        EXPECT_TRUE(name == "espeak-ng" || name == "flite" || name == "festival") << name;
      }
      sequences += v["sequences"].get<int64_t>();
      const auto f = v["frames"].get<int64_t>();
      frames += f;
      lip += static_cast<double>(f) * v["lip_error_mm"].get<double>();
      rec += static_cast<double>(f) * v["reconstruction_lip_error_mm"].get<double>();
      reg += static_cast<double>(f) * v["regression_baseline_lip_error_mm"].get<double>();
    }
    EXPECT_EQ(sequences, j["sequences"].get<int64_t>()) << groups;
    ASSERT_EQ(frames, j["frames"].get<int64_t>()) << groups;
    // The lip error is a mean over frames, so the groups' frame-weighted mean is the whole's.
    const double n = static_cast<double>(frames);
    EXPECT_NEAR(lip / n, j["lip_error_mm"].get<double>(), 1e-6) << groups;
    EXPECT_NEAR(rec / n, j["modes"]["reconstruction"]["lip_error_mm"].get<double>(), 1e-6);
    EXPECT_NEAR(reg / n, j["modes"]["regression_baseline"]["lip_error_mm"].get<double>(), 1e-6);
  }
}

TEST(MeshtalkEval, AWholeDatasetOrAMissingSplitIsNamed) {
  const Outcome whole = meshtalk({"eval", "--model", kFloat, "--data", kModels + "/dataset"});
  EXPECT_EQ(whole.exit_code, 1);
  EXPECT_THAT(whole.err, HasSubstr("a whole dataset; give one split"));
  const Outcome nosplit = meshtalk({"eval", "--model", kFloat, "--data", kModels + "/dataset/nope"});
  EXPECT_EQ(nosplit.exit_code, 1);
  EXPECT_THAT(nosplit.err, HasSubstr("no split 'nope'"));
}

TEST(MeshtalkQuantcheck, Int8StaysWithinATenthOfAMillimetreAndFivePercentOfTheLipError) {
  const Outcome sut = meshtalk({"quantcheck", "--float", kFloat, "--int8", kInt8, "--data", kTest, "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto j = parse(sut.out);
  EXPECT_LE(j["mean_vertex_diff_mm"].get<double>(), 0.1);
  EXPECT_GE(j["max_vertex_diff_mm"].get<double>(), j["mean_vertex_diff_mm"].get<double>());
  const double lf = j["lip_error_float_mm"].get<double>(), lq = j["lip_error_int8_mm"].get<double>();
  EXPECT_NEAR(lq, lf, 0.05 * lf);
  EXPECT_NEAR(j["lip_error_int8_end_to_end_mm"].get<double>(),
              j["lip_error_float_end_to_end_mm"].get<double>(),
              0.05 * j["lip_error_float_end_to_end_mm"].get<double>());
}

TEST(MeshtalkQuantcheck, RefusesTwoFloatModels) {
  const Outcome sut = meshtalk({"quantcheck", "--float", kFloat, "--int8", kFloat, "--data", kTest});
  EXPECT_EQ(sut.exit_code, 1);
  EXPECT_THAT(sut.err, HasSubstr("is not quantized"));
}

// ---- retarget and dub -------------------------------------------------------------------

TEST(MeshtalkRetarget, OntoItsOwnFaceReproducesTheSequenceWithinTheReconstructionError) {
  const fs::path dir = scratch("retarget");
  const TestSequence s = first_test_sequence(dir);
  const Outcome sut = meshtalk({"retarget", "--model", kFloat, "--meshes", (dir / "truth").string(),
                                "--audio", s.audio, "--template", (dir / "person.obj").string(),
                                "--source-template", (dir / "person.obj").string(), "--out",
                                (dir / "out").string(), "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(parse(sut.out)["frames"], s.frames);
  const auto got = read_folder(dir / "out", s.frames);
  ASSERT_EQ(got.size(), s.truth.size());
  // The reconstruction of the same sequence through the runtime: encode + decode.
  auto m = Model::load(kFloat);
  ASSERT_TRUE(m.ok());
  auto audio = sim::read_audio_file(s.audio);
  auto codes = (*m)->audio_codes(audio->samples, s.frames);
  auto enc = (*m)->encode(s.truth, *codes, s.templ);
  auto rec = (*m)->decode(*enc, s.templ);
  ASSERT_TRUE(rec.ok());
  const double recon_error = mean_vertex_error(*rec, s.truth);
  EXPECT_LE(mean_vertex_error(got, s.truth), recon_error * 1.01 + 1e-4);
  EXPECT_LT(recon_error, 3.0);  // mm: the tiny model does reconstruct

  // Onto another face: the motion follows, the face is the other one's.
  const Outcome other = meshtalk({"retarget", "--model", kFloat, "--meshes", (dir / "truth").string(),
                                  "--audio", s.audio, "--template", (dir / "person.obj").string(),
                                  "--out", (dir / "onto-neutral").string()});
  EXPECT_EQ(other.exit_code, 0) << other.err;
  fs::remove_all(dir);
}

TEST(MeshtalkDub, EncodesTheMeshesWithTheNewAudioAndDecodesOnTheSameFace) {
  const fs::path dir = scratch("dub");
  const TestSequence s = first_test_sequence(dir);
  auto other = talker::read_sequence(kTest + "/seq_000003");
  ASSERT_TRUE(other.ok());
  const Outcome sut = meshtalk({"dub", "--model", kFloat, "--meshes", (dir / "truth").string(),
                                "--audio", other->audio_path, "--template",
                                (dir / "person.obj").string(), "--out", (dir / "dubbed").string(),
                                "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const uint32_t frames = std::min(s.frames, other->frames);
  EXPECT_EQ(parse(sut.out)["frames"], frames);
  EXPECT_THAT(sut.err, ::testing::AnyOf(HasSubstr("using the first"), ::testing::IsEmpty()));
  const auto got = read_folder(dir / "dubbed", frames);
  // What dubbing is: codes from (these meshes, the new audio's codes), decoded on this face.
  auto m = Model::load(kFloat);
  ASSERT_TRUE(m.ok());
  auto audio = sim::read_audio_file(other->audio_path);
  auto codes = (*m)->audio_codes(audio->samples, frames);
  const size_t stride = s.templ.size();
  auto enc = (*m)->encode(std::span(s.truth).first(stride * frames), *codes, s.templ);
  auto want = (*m)->decode(*enc, s.templ);
  ASSERT_TRUE(want.ok());
  EXPECT_LT(mean_vertex_error(got, *want), 1e-3);
  // (Whether the mouth then follows the new audio while the upper face stays is a property
  // of the trained model: the tiny test model has barely learnt it; models/MODEL.md.)
  fs::remove_all(dir);
}

// ---- bench ------------------------------------------------------------------------------

TEST(MeshtalkBench, ReportsTheRuntimeAndTheReferenceSideBySide) {
  const Outcome sut = meshtalk({"bench", "--model", kInt8, "--seconds", "3", "--reference-seconds",
                                "1", "--json"});
  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto j = parse(sut.out);
  for (const char* key : {"rtf", "frame_ms_p50", "frame_ms_p99", "rss_mb", "reference_rtf", "speedup"})
    EXPECT_TRUE(j[key].is_number()) << key;
  EXPECT_EQ(j["frames"], 87);  // 3 s streamed, no finish(): the last 125 ms wait for look-ahead
  EXPECT_GE(j["frame_ms_p99"].get<double>(), j["frame_ms_p50"].get<double>());
  EXPECT_TRUE(j["float"].is_object());  // model.pt beside model_int8.pt
  EXPECT_GT(j["speedup"].get<double>(), 1.0);
  const Outcome heads = meshtalk({"bench", "--model", kInt8, "--heads", "64"});
  EXPECT_EQ(heads.exit_code, 1);
  EXPECT_THAT(heads.err, HasSubstr("has 4 heads, not 64"));
}

}  // namespace
}  // namespace mt::inference
