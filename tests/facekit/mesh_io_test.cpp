// write_mesh / read_mesh (OpenMesh): formats by extension, exact round trips, errors.
#include "mt/facekit/mesh_io.h"

#include <gtest/gtest.h>

#include <cstring>

#include "facekit_test_util.h"

namespace mt::facekit {
namespace {

using testing::read_text;
using testing::TempDir;
using testing::write_text;

// Two triangles of a unit square plus a tip, with coordinates that need all 9 digits.
Mesh small_mesh() {
  Mesh m;
  m.positions = {0.1f,  0.2f,  0.3f, 1.0f / 3.0f, -2.5e-7f, 7.0f,  12345.678f, 1.0f,
                 -0.0f, -1.1f, 2.2f, 3.3f,        0.5f,     0.25f, 1e-3f};
  m.triangles = {0, 1, 2, 0, 2, 3, 2, 1, 4};
  return m;
}

void expect_same(const Mesh& got, const Mesh& want) {
  ASSERT_EQ(got.positions.size(), want.positions.size());
  EXPECT_EQ(std::memcmp(got.positions.data(), want.positions.data(), want.positions.size() * 4), 0);
  EXPECT_EQ(got.triangles, want.triangles);
}

TEST(MeshIo, BinaryPlyRoundTripIsExact) {
  TempDir dir;
  const Mesh want = small_mesh();
  const std::string path = dir.file("m.ply");

  ASSERT_TRUE(write_mesh(path, want.positions, want.triangles).ok());
  const auto sut = read_mesh(path);

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  expect_same(*sut, want);
  EXPECT_NE(read_text(path).find("format binary_little_endian"), std::string::npos);
}

TEST(MeshIo, AsciiPlyRoundTripIsExact) {
  TempDir dir;
  const Mesh want = small_mesh();
  const std::string path = dir.file("m.PLY");

  ASSERT_TRUE(write_mesh(path, want.positions, want.triangles, {.ascii_ply = true}).ok());
  const auto sut = read_mesh(path);

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  expect_same(*sut, want);
  EXPECT_NE(read_text(path).find("format ascii"), std::string::npos);
}

TEST(MeshIo, ObjRoundTripIsExact) {
  TempDir dir;
  const Mesh want = small_mesh();
  const std::string path = dir.file("m.obj");

  ASSERT_TRUE(write_mesh(path, want.positions, want.triangles).ok());
  const auto sut = read_mesh(path);

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  expect_same(*sut, want);
}

TEST(MeshIo, ReadTriangulatesPolygonsAsAFanFromTheFirstVertex) {
  TempDir dir;
  write_text(dir.file("quad.obj"),
             "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\n"
             "f 1 2 3 4\nf 2 5 6 3\n");

  const auto sut = read_mesh(dir.file("quad.obj"));

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(sut->positions.size(), 18u);
  EXPECT_EQ(sut->triangles, (std::vector<uint32_t>{0, 1, 2, 0, 2, 3, 1, 4, 5, 1, 5, 2}));
}

TEST(MeshIo, UnknownExtensionIsNotSupportedAndNamesTheFile) {
  TempDir dir;
  const Mesh m = small_mesh();

  const Status written = write_mesh(dir.file("m.stl"), m.positions, m.triangles);
  const auto read = read_mesh(dir.file("m.off"));

  EXPECT_EQ(written.code(), Errc::kNotSupported);
  EXPECT_NE(written.error().message().find("m.stl"), std::string::npos);
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.error().code(), Errc::kNotSupported);
}

TEST(MeshIo, MissingFileIsNotFoundAndNamesIt) {
  const auto sut = read_mesh("/nonexistent/face.ply");

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("/nonexistent/face.ply"), std::string::npos);
}

TEST(MeshIo, GarbageFileIsCorrupt) {
  TempDir dir;
  write_text(dir.file("bad.ply"), "this is not a ply file\n");

  const auto sut = read_mesh(dir.file("bad.ply"));

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_NE(sut.error().message().find("bad.ply"), std::string::npos);
}

TEST(MeshIo, WriteRejectsAnIndexOutOfRange) {
  TempDir dir;
  const Mesh m = small_mesh();
  const std::vector<uint32_t> tri = {0, 1, 5};

  const Status sut = write_mesh(dir.file("m.ply"), m.positions, tri);

  EXPECT_EQ(sut.code(), Errc::kInvalidArgument);
  EXPECT_NE(sut.error().message().find("vertex 5 of 5"), std::string::npos)
      << sut.error().message();
}

TEST(MeshIo, WriteRejectsNonManifoldTriangles) {
  TempDir dir;
  const Mesh m = small_mesh();
  const std::vector<uint32_t> tri = {0, 1, 2, 0, 1, 3};  // edge 0→1 used twice in one direction

  const Status sut = write_mesh(dir.file("m.ply"), m.positions, tri);

  EXPECT_EQ(sut.code(), Errc::kInvalidArgument);
  EXPECT_NE(sut.error().message().find("1 of 2"), std::string::npos) << sut.error().message();
}

TEST(MeshIo, UnwritablePathIsAnErrorNamingIt) {
  const Mesh m = small_mesh();

  const Status sut = write_mesh("/nonexistent/dir/m.ply", m.positions, m.triangles);

  ASSERT_FALSE(sut.ok());
  EXPECT_NE(sut.error().message().find("/nonexistent/dir/m.ply"), std::string::npos);
}

}  // namespace
}  // namespace mt::facekit
