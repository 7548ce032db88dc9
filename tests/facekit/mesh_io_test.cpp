// mt::mesh write_mesh / read_mesh (OpenMesh): formats by extension, exact round trips, errors.
// Here, beside the face model's tests, for their temporary-folder helpers.
#include "mt/mesh/mesh_io.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>
#include <limits>

#include "facekit_test_util.h"

namespace mt::facekit {
namespace {

using mesh::Mesh;
using mesh::read_mesh;
using mesh::write_mesh;
using ::testing::HasSubstr;
using testing::read_text;
using testing::TempDir;
using testing::write_text;

// Two triangles of a unit square plus a tip, with coordinates that need all 9 digits (all
// within read_mesh's 10 m bound).
Mesh small_mesh() {
  Mesh m;
  m.positions = {0.1f,  0.2f,  0.3f, 1.0f / 3.0f, -2.5e-7f, 7.0f,  -9876.543f, 1.0f,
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

// Found by fuzzing (tests/fuzz/fuzz_template.cpp): OpenMesh reserved memory for the header's
// counts before reading a byte of the body, 38 GB for this file.
TEST(MeshIo, PlyDeclaringMoreElementsThanItsBytesIsCorruptAndSaysSo) {
  TempDir dir;
  write_text(dir.file("forged.ply"),
             "ply\nformat ascii 1.0\nelement vertex 400000000\nproperty float x\n"
             "property float y\nproperty float z\nend_header\n0 0 0\n");

  const auto sut = read_mesh(dir.file("forged.ply"));

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_THAT(sut.error().message(), HasSubstr("forged.ply"));
  EXPECT_THAT(sut.error().message(),
              HasSubstr("forged.ply:3: PLY header: declares 400000000 vertex"));
}

// Found by fuzzing: OpenMesh's PLY reader looped forever on this header (a mangled property line).
TEST(MeshIo, PlyHeaderWithAnUnknownLineIsCorruptNamingTheLine) {
  TempDir dir;
  write_text(dir.file("mangled.ply"),
             "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\npr(operty float*y\n"
             "pro0v 0 0 0\nv 1 0 0\nv 0 1 0\nv per");

  const auto sut = read_mesh(dir.file("mangled.ply"));

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_THAT(sut.error().message(), HasSubstr("mangled.ply:5: PLY header: unknown line"));
}

// Found by fuzzing: OpenMesh's PLY reader crashed (SIGSEGV) on a property before any element.
TEST(MeshIo, PlyPropertyBeforeAnyElementIsCorrupt) {
  TempDir dir;
  write_text(dir.file("orphan.ply"),
             "ply\nformat ascii 1.0\nproperty float z\nelement face 0\nend_header\n");

  const auto sut = read_mesh(dir.file("orphan.ply"));

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_THAT(sut.error().message(), HasSubstr("orphan.ply:3: PLY header: a property before"));
}

// Found by fuzzing (tests/fuzz/findings, now corpus/template/ply-face-count): OpenMesh's ASCII
// reader took "3-3" as a list length and grew the face list to 2 GB.
TEST(MeshIo, PlyBodyWithAStrayTokenInAFaceIsCorruptNamingTheLine) {
  TempDir dir;
  write_text(dir.file("stray.ply"),
             "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
             "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
             "end_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 3-3 0 2 3\n");

  const auto sut = read_mesh(dir.file("stray.ply"));

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_THAT(sut.error().message(),
              HasSubstr("stray.ply:15: PLY face 2 (1-based): '3-3' is not a int"));
}

TEST(MeshIo, PlyBodyShorterThanItsHeaderIsCorrupt) {
  TempDir dir;
  write_text(dir.file("short.ply"),
             "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
             "property float z\nend_header\n0 0 0\n1 0 0\n");

  const auto sut = read_mesh(dir.file("short.ply"));

  ASSERT_FALSE(sut.ok());
  EXPECT_THAT(sut.error().message(), HasSubstr("short.ply: the body ends before PLY vertex 3"));
}

TEST(MeshIo, PlyListLongerThanAPolygonIsCorrupt) {
  TempDir dir;
  write_text(dir.file("long.ply"),
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
             "property float z\nelement face 1\nproperty list int int vertex_indices\n"
             "end_header\n0 0 0\n100000 0 0 0\n");

  const auto sut = read_mesh(dir.file("long.ply"));

  ASSERT_FALSE(sut.ok());
  EXPECT_THAT(sut.error().message(),
              HasSubstr("long.ply:11: PLY face 1 (1-based): list length '100000'"));
}

TEST(MeshIo, BinaryPlyWithAForgedListLengthIsCorrupt) {
  TempDir dir;
  const Mesh m = small_mesh();
  ASSERT_TRUE(write_mesh(dir.file("m.ply"), m.positions, m.triangles).ok());
  std::string bytes = read_text(dir.file("m.ply"));
  // The first face's length byte (uchar) follows the vertices: 3 floats each.
  const std::size_t body = bytes.find("end_header\n") + 11;
  const std::size_t first_face = body + m.positions.size() * 4;
  ASSERT_EQ(bytes[first_face], 3);
  bytes[first_face] = static_cast<char>(200);
  write_text(dir.file("m.ply"), bytes);

  const auto sut = read_mesh(dir.file("m.ply"));

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_THAT(sut.error().message(), HasSubstr("a list length outside [0, 64]"));
}

TEST(MeshIo, TruncatedBinaryPlyIsCorrupt) {
  TempDir dir;
  const Mesh m = small_mesh();
  ASSERT_TRUE(write_mesh(dir.file("m.ply"), m.positions, m.triangles).ok());
  std::string bytes = read_text(dir.file("m.ply"));
  write_text(dir.file("m.ply"), bytes.substr(0, bytes.size() - 5));

  const auto sut = read_mesh(dir.file("m.ply"));

  ASSERT_FALSE(sut.ok());
  EXPECT_THAT(sut.error().message(), HasSubstr("the body ends inside PLY face"));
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

// ---- untrusted templates (issue 21, item 5) -------------------------------------------
// OpenMesh used to drop a `v` line it could not parse and read NaN and 1e38 as they came: a
// bad template was reported as "6705 vertices, but the model has 6706", or animated far
// outside the frame with exit 0. Every vertex line is now checked, and the first bad one
// named by file, line and column.

constexpr const char* kTriangle = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\n";

Error read_error(TempDir& dir, const std::string& name, const std::string& text) {
  write_text(dir.file(name), text);
  auto sut = read_mesh(dir.file(name));
  if (sut.ok()) return Error(Errc::kInternal, "(accepted)");
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  return sut.error();
}

TEST(MeshIoUntrusted, AnUnparsableCoordinateNamesFileLineAndColumn) {
  TempDir dir;
  const Error sut = read_error(dir, "t.obj", std::string(kTriangle) + "v 1.0 abc 2.0\nf 1 2 3\n");
  EXPECT_THAT(sut.message(), HasSubstr(dir.file("t.obj") + ":4:7: vertex coordinate 1 is 'abc'"));
}

TEST(MeshIoUntrusted, NonFiniteCoordinatesAreRefused) {
  for (const char* bad : {"nan", "-nan", "inf", "-infinity", "NaN"}) {
    TempDir dir;
    const Error sut =
        read_error(dir, "t.obj", std::string(kTriangle) + "v 0 0 " + bad + "\nf 1 2 3\n");
    EXPECT_THAT(sut.message(), HasSubstr("t.obj:4:7: vertex coordinate 2 is '" + std::string(bad) +
                                         "', not finite"));
  }
}

// Coordinates are millimetres: the bound is 10 m, 10000.
TEST(MeshIoUntrusted, AVertexBeyondTenMetresIsRefused) {
  TempDir dir;
  const Error sut = read_error(dir, "t.obj", std::string(kTriangle) + "v 1e38 0 0\nf 1 2 3\n");
  EXPECT_THAT(sut.message(),
              HasSubstr("t.obj:4:3: vertex 4 is 1e+38 from the origin, beyond the bound 10000"));
  // Beyond float: it used to become inf.
  const Error huge = read_error(dir, "u.obj", std::string(kTriangle) + "v 0 1e39 0\n");
  EXPECT_THAT(huge.message(), HasSubstr("u.obj:4:5: vertex coordinate 1 is '1e39'"));
}

TEST(MeshIoUntrusted, AFaceReferringToAMissingVertexNamesItsLineAndColumn) {
  TempDir dir;
  const Error sut = read_error(dir, "t.obj", std::string(kTriangle) + "f 1 2 3\nf 1 3 9\n");
  EXPECT_THAT(sut.message(), HasSubstr("t.obj:5:7: face vertex reference 9 is out of range"));
  const Error zero = read_error(dir, "u.obj", std::string(kTriangle) + "f 1 2 x\n");
  EXPECT_THAT(zero.message(), HasSubstr("u.obj:4:7: face vertex reference 'x'"));
}

TEST(MeshIoUntrusted, ABinaryFileIsRefusedAsNotText) {
  TempDir dir;
  std::string bytes = std::string(kTriangle) + "f 1 2 3\n";
  bytes += std::string(
      "\x7f"
      "ELF\x02\x01\x01\0\0\0",
      11);
  const Error sut = read_error(dir, "t.obj", bytes);
  EXPECT_THAT(sut.message(), HasSubstr("t.obj:5:1: byte 0x7f: binary data, not OBJ text"));
}

TEST(MeshIoUntrusted, APlyWithANonFiniteOrFarVertexIsRefusedNamingTheVertex) {
  TempDir dir;
  Mesh m = small_mesh();
  m.positions[4] = std::numeric_limits<float>::quiet_NaN();
  ASSERT_TRUE(write_mesh(dir.file("n.ply"), m.positions, m.triangles).ok());
  m.positions[4] = 0.0f;
  m.positions[9] = 1e30f;
  ASSERT_TRUE(write_mesh(dir.file("f.ply"), m.positions, m.triangles).ok());

  const auto nan = read_mesh(dir.file("n.ply"));
  const auto far = read_mesh(dir.file("f.ply"));

  ASSERT_FALSE(nan.ok());
  EXPECT_THAT(nan.error().message(),
              HasSubstr("n.ply: vertex 2 (1-based) has a coordinate that is not finite"));
  ASSERT_FALSE(far.ok());
  EXPECT_THAT(far.error().message(),
              HasSubstr("f.ply: vertex 4 (1-based) is 1e+30 mm from the origin"));
}

}  // namespace
}  // namespace mt::facekit
