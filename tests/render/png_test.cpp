#include "mt/render/png.h"

#include <gtest/gtest.h>
#include <png.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <memory>

namespace mt::render {
namespace {

namespace fs = std::filesystem;

class PngTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("mt_render_png_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

Image gradient(int w, int h) {
  Image image(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      uint8_t* p = image.pixel(x, y);
      p[0] = static_cast<uint8_t>(x * 7);
      p[1] = static_cast<uint8_t>(y * 13);
      p[2] = static_cast<uint8_t>(x ^ y);
    }
  return image;
}

TEST_F(PngTest, RoundTripKeepsEveryPixel) {
  const Image image = gradient(37, 21);
  const std::string path = (dir_ / "a.png").string();

  ASSERT_TRUE(write_png(path, image).ok());
  auto back = read_png(path);

  ASSERT_TRUE(back.ok()) << back.error().to_string();
  EXPECT_EQ(back->width, 37);
  EXPECT_EQ(back->height, 21);
  EXPECT_EQ(back->rgb, image.rgb);
}

TEST_F(PngTest, FileIsAPngThatLibpngReadsAsRgb8) {
  // Independently of read_png: libpng's own reader on the bytes.
  const std::string path = (dir_ / "b.png").string();
  ASSERT_TRUE(write_png(path, gradient(16, 9)).ok());
  png_image png{};
  png.version = PNG_IMAGE_VERSION;
  ASSERT_NE(png_image_begin_read_from_file(&png, path.c_str()), 0) << png.message;
  EXPECT_EQ(png.width, 16u);
  EXPECT_EQ(png.height, 9u);
  EXPECT_EQ(png.format & PNG_FORMAT_FLAG_COLOR, PNG_FORMAT_FLAG_COLOR);
  EXPECT_EQ(png.format & PNG_FORMAT_FLAG_ALPHA, 0u);
  png_image_free(&png);
}

TEST_F(PngTest, UnwritablePathIsAnErrorNamingTheFile) {
  const std::string path = (dir_ / "missing" / "c.png").string();
  const Status st = write_png(path, gradient(4, 4));
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.code(), Errc::kNotFound);
  EXPECT_NE(st.error().message().find(path), std::string::npos) << st.error().message();
}

TEST_F(PngTest, FailureLeavesNoFileBehind) {
  // A folder where the PNG should go: the rename fails after the data was written.
  const fs::path target = dir_ / "taken.png";
  fs::create_directories(target / "sub");
  const Status st = write_png(target.string(), gradient(4, 4));
  ASSERT_FALSE(st.ok());
  std::size_t entries = 0;
  for (const auto& e : fs::directory_iterator(dir_)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1u) << "only the folder that was there";
}

TEST_F(PngTest, EmptyImageIsRejected) {
  EXPECT_EQ(write_png((dir_ / "d.png").string(), Image()).code(), Errc::kInvalidArgument);
}

TEST_F(PngTest, ReadingANonPngIsBadFormat) {
  const std::string path = (dir_ / "e.png").string();
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "w"), &std::fclose);
  ASSERT_NE(f, nullptr);
  std::fputs("not a png", f.get());
  f.reset();
  auto back = read_png(path);
  ASSERT_FALSE(back.ok());
  EXPECT_EQ(back.error().code(), Errc::kBadFormat);
  EXPECT_EQ(read_png((dir_ / "none.png").string()).error().code(), Errc::kNotFound);
}

}  // namespace
}  // namespace mt::render
