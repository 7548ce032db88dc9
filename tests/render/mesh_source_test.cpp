#include "mt/render/mesh_source.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

namespace mt::render {
namespace {

namespace fs = std::filesystem;

class MeshSourceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("mt_render_mesh_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  // A unit quad (two triangles after the fan split) shifted by `x`.
  void write_quad(const std::string& name, float x) const {
    std::ofstream f(dir_ / name);
    f << "v " << x << " 0 0\nv " << x + 1 << " 0 0\nv " << x + 1 << " 1 0\nv " << x << " 1 0\n"
      << "f 1 2 3 4\n";
  }
  fs::path dir_;
};

TEST_F(MeshSourceTest, ReadsObjKeepingVertexOrderAndSplittingQuads) {
  write_quad("q.obj", 5);
  auto sut = read_mesh_file((dir_ / "q.obj").string());
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(sut->positions, (std::vector<float>{5, 0, 0, 6, 0, 0, 6, 1, 0, 5, 1, 0}));
  EXPECT_EQ(sut->triangles, (std::vector<uint32_t>{0, 1, 2, 0, 2, 3}));
}

TEST_F(MeshSourceTest, FolderFramesComeInFileNameOrder) {
  write_quad("frame_000002.obj", 2);
  write_quad("frame_000000.obj", 0);
  write_quad("frame_000001.obj", 1);
  std::ofstream(dir_ / "notes.txt") << "ignored";
  auto sut = MeshDirectorySource::open(dir_.string());
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ASSERT_EQ((*sut)->frame_count(), 3u);
  MeshData frame;
  for (std::size_t i = 0; i < 3; ++i) {
    ASSERT_TRUE((*sut)->read(i, &frame).ok());
    EXPECT_EQ(frame.positions[0], static_cast<float>(i));
  }
  EXPECT_EQ((*sut)->read(3, &frame).code(), Errc::kInvalidArgument);
}

TEST_F(MeshSourceTest, MissingOrEmptyFolderIsNotFound) {
  EXPECT_EQ(MeshDirectorySource::open((dir_ / "none").string()).error().code(), Errc::kNotFound);
  EXPECT_EQ(MeshDirectorySource::open(dir_.string()).error().code(), Errc::kNotFound);
}

TEST_F(MeshSourceTest, UnreadableFileIsAnErrorNamingIt) {
  const std::string path = (dir_ / "broken.ply").string();
  std::ofstream(path) << "ply\nformat nonsense\n";
  auto sut = read_mesh_file(path);
  ASSERT_FALSE(sut.ok());
  EXPECT_NE(sut.error().message().find(path), std::string::npos);
  EXPECT_EQ(read_mesh_file((dir_ / "absent.obj").string()).error().code(), Errc::kNotFound);
}

}  // namespace
}  // namespace mt::render
