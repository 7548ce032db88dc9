#include "mt/render/video_writer.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

namespace mt::render {
namespace {

namespace fs = std::filesystem;

// A mono PCM16 WAV of `seconds` of a quiet tone.
void write_wav(const std::string& path, double seconds, int rate = 16000) {
  const auto n = static_cast<uint32_t>(seconds * rate);
  std::ofstream f(path, std::ios::binary);
  const auto u32 = [&](uint32_t v) { f.write(reinterpret_cast<const char*>(&v), 4); };
  const auto u16 = [&](uint16_t v) { f.write(reinterpret_cast<const char*>(&v), 2); };
  f.write("RIFF", 4);
  u32(36 + 2 * n);
  f.write("WAVEfmt ", 8);
  u32(16);
  u16(1);  // PCM
  u16(1);  // mono
  u32(rate);
  u32(rate * 2);
  u16(2);
  u16(16);
  f.write("data", 4);
  u32(2 * n);
  for (uint32_t i = 0; i < n; ++i)
    u16(static_cast<uint16_t>(static_cast<int16_t>((i % 40) * 100 - 2000)));
}

// stdout of a command (test-only helper; the paths involved are our own temp names).
std::string run(const std::string& command) {
  std::unique_ptr<FILE, int (*)(FILE*)> p(::popen(command.c_str(), "r"), &::pclose);
  std::string out;
  if (!p) return out;
  char buf[256];
  while (std::fgets(buf, sizeof buf, p.get())) out += buf;
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

// (Designated initialisers would trip GCC 12's -Wmissing-field-initializers.)
VideoOptions with(void (*set)(VideoOptions&)) {
  VideoOptions o;
  set(o);
  return o;
}

Image frame(int w, int h, uint8_t shade) {
  Image image(w, h);
  for (std::size_t i = 0; i < image.rgb.size(); ++i)
    image.rgb[i] = static_cast<uint8_t>(shade + (i % 3) * 40);
  return image;
}

class VideoWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto encoder = resolve_video_encoder("ffmpeg", "auto");
    if (!encoder.ok()) GTEST_SKIP() << encoder.error().to_string();
    encoder_ = *encoder;
    dir_ = fs::temp_directory_path() /
           ("mt_render_video_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  std::vector<std::string> files() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_))
      names.push_back(e.path().filename().string());
    return names;
  }
  std::string probe(const std::string& path, const std::string& what) const {
    return run("ffprobe -v error " + what + " -of csv=p=0 '" + path + "'");
  }
  fs::path dir_;
  std::string encoder_;
};

TEST_F(VideoWriterTest, WritesEveryFrameAsH264) {
  const std::string path = (dir_ / "clip.mp4").string();
  auto sut = VideoWriter::open(path, 64, 48);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();

  for (int i = 0; i < 15; ++i)
    ASSERT_TRUE((*sut)->write_frame(frame(64, 48, static_cast<uint8_t>(i * 8))).ok());
  const Status st = (*sut)->finish();

  ASSERT_TRUE(st.ok()) << st.error().to_string();
  EXPECT_EQ((*sut)->frames_written(), 15u);
  EXPECT_EQ(probe(path, "-count_frames -select_streams v:0 -show_entries stream=nb_read_frames"),
            "15");
  EXPECT_EQ(probe(path, "-select_streams v:0 -show_entries stream=codec_name"),
            encoder_ == "libx264" ? "h264" : "mpeg4");
  EXPECT_EQ(probe(path, "-select_streams v:0 -show_entries stream=pix_fmt"), "yuv420p");
  EXPECT_EQ(probe(path, "-select_streams v:0 -show_entries stream=r_frame_rate"), "30/1");
  EXPECT_EQ(files(), std::vector<std::string>{"clip.mp4"}) << "no temporary file left";
}

TEST_F(VideoWriterTest, MuxesTheAudioCutToTheFrames) {
  const std::string wav = (dir_ / "voice.wav").string();
  write_wav(wav, 2.0);
  const std::string path = (dir_ / "talk.mp4").string();
  VideoOptions options;
  options.fps = 25;
  options.audio_path = wav;
  auto sut = VideoWriter::open(path, 32, 32, options);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();

  for (int i = 0; i < 25; ++i) ASSERT_TRUE((*sut)->write_frame(frame(32, 32, 10)).ok());
  const Status st = (*sut)->finish();

  ASSERT_TRUE(st.ok()) << st.error().to_string();
  EXPECT_EQ(probe(path, "-count_frames -select_streams v:0 -show_entries stream=nb_read_frames"),
            "25");
  EXPECT_EQ(probe(path, "-select_streams a:0 -show_entries stream=codec_name"), "aac");
  const double duration = std::stod(probe(path, "-show_entries format=duration"));
  EXPECT_NEAR(duration, 1.0, 0.1) << "-shortest: the 2 s of audio end with the 1 s of frames";
}

TEST_F(VideoWriterTest, UnwritableOutputPathIsAnErrorNamingIt) {
  const std::string path = (dir_ / "no" / "such" / "out.mp4").string();
  auto sut = VideoWriter::open(path, 32, 32);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find(path), std::string::npos) << sut.error().message();
}

TEST_F(VideoWriterTest, FfmpegFailureReportsItsStderrAndLeavesNoFile) {
  const std::string bad = (dir_ / "bad.wav").string();
  std::ofstream(bad) << "this is not a WAV file";
  const std::string path = (dir_ / "out.mp4").string();
  VideoOptions options;
  options.audio_path = bad;
  auto sut = VideoWriter::open(path, 32, 32, options);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();

  Status st;
  for (int i = 0; i < 200 && st.ok(); ++i) st = (*sut)->write_frame(frame(32, 32, 0));
  if (st.ok()) st = (*sut)->finish();

  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.error().message().find(path), std::string::npos) << st.error().message();
  EXPECT_NE(st.error().message().find("bad.wav"), std::string::npos)
      << "ffmpeg's own message names the input: " << st.error().message();
  EXPECT_EQ(files(), std::vector<std::string>{"bad.wav"});
}

TEST_F(VideoWriterTest, AbandonedWriterLeavesNoFile) {
  {
    auto sut = VideoWriter::open((dir_ / "gone.mp4").string(), 32, 32);
    ASSERT_TRUE(sut.ok()) << sut.error().to_string();
    ASSERT_TRUE((*sut)->write_frame(frame(32, 32, 0)).ok());
  }
  EXPECT_TRUE(files().empty());
}

TEST_F(VideoWriterTest, MissingFfmpegIsAClearError) {
  auto sut = VideoWriter::open((dir_ / "x.mp4").string(), 32, 32, with([](VideoOptions& o) {
                                 o.ffmpeg = "/nonexistent/bin/ffmpeg-missing";
                               }));
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("/nonexistent/bin/ffmpeg-missing"), std::string::npos)
      << sut.error().message();
  EXPECT_TRUE(files().empty());
}

TEST_F(VideoWriterTest, RejectsOddSizesWrongFramesAndEmptyVideos) {
  EXPECT_EQ(VideoWriter::open((dir_ / "odd.mp4").string(), 33, 32).error().code(),
            Errc::kInvalidArgument);
  EXPECT_EQ(VideoWriter::open((dir_ / "fps.mp4").string(), 32, 32,
                              with([](VideoOptions& o) { o.fps = 0; }))
                .error()
                .code(),
            Errc::kInvalidArgument);
  auto sut = VideoWriter::open((dir_ / "v.mp4").string(), 32, 32);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ((*sut)->write_frame(frame(16, 16, 0)).code(), Errc::kInvalidArgument);
  EXPECT_EQ((*sut)->finish().code(), Errc::kInvalidArgument) << "no frames";
  EXPECT_TRUE(files().empty());
}

TEST_F(VideoWriterTest, UnknownEncoderIsNotSupported) {
  auto sut = VideoWriter::open((dir_ / "v.mp4").string(), 32, 32,
                               with([](VideoOptions& o) { o.codec = "no-such-codec"; }));
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotSupported);
}

}  // namespace
}  // namespace mt::render
