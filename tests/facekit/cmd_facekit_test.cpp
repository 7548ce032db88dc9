// `meshtalk-lab facekit` (firmware-host/cli/cmd_facekit.cpp), called in-process.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <span>
#include <string>
#include <vector>

#include "facekit_test_util.h"
#include "mt/facekit/face_model.h"
#include "mt/facekit/import.h"
#include "mt/inference/blendshapes.h"
#include "mt/mesh/mesh_io.h"

namespace mt::cli {
int cmd_facekit(std::span<const std::string> args);
}  // namespace mt::cli

namespace mt::facekit {
namespace {

using testing::FakeCheckout;
using testing::TempDir;
using testing::write_text;

int run(std::vector<std::string> args) {
  return cli::cmd_facekit(std::span<const std::string>(args));
}

std::string landmarks_file(const TempDir& dir) {
  std::string text;
  for (uint32_t i : FakeCheckout::landmarks()) text += std::to_string(i) + "\n";
  write_text(dir.file("landmarks.txt"), text);
  return dir.file("landmarks.txt");
}

TEST(CmdFacekit, ImportWritesAFolderThatLoads) {
  TempDir checkout, out;
  testing::write_fake_checkout(checkout.path());
  write_text(checkout.file("names.txt"), "browDown_L\neyeBlink_L\njawOpen\nmouthClose\n");

  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  const int code =
      run({"import", checkout.path(), "--out", out.path(), "--vertices", "20", "--narrow-vertices",
           "12", "--identities", "3", "--expressions", checkout.file("names.txt"), "--landmarks",
           landmarks_file(checkout), "--json"});
  const std::string err = ::testing::internal::GetCapturedStderr();
  const std::string json = ::testing::internal::GetCapturedStdout();

  EXPECT_EQ(code, 0) << json << err;
  EXPECT_NE(json.find("\"ok\":true"), std::string::npos) << json;
  EXPECT_NE(json.find("\"narrow_polygons\":5"), std::string::npos) << json;
  EXPECT_NE(err.find("importing 8/8"), std::string::npos) << err;  // progress on stderr
  EXPECT_TRUE(FaceModel::load(out.path()).ok());
}

TEST(CmdFacekit, ImportOfTheDefault53ShapesNamesTheFirstMissingOne) {
  TempDir checkout, out;
  testing::write_fake_checkout(checkout.path());

  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  const int code =
      run({"import", checkout.path(), "--out", out.path(), "--vertices", "20", "--narrow-vertices",
           "12", "--identities", "3", "--landmarks", landmarks_file(checkout), "--json"});
  const std::string err = ::testing::internal::GetCapturedStderr();
  const std::string json = ::testing::internal::GetCapturedStdout();

  EXPECT_EQ(code, 1);
  EXPECT_NE(err.find("browDown_R.obj"), std::string::npos) << err;
  EXPECT_NE(json.find("\"code\":\"not_found\""), std::string::npos) << json;
}

TEST(CmdFacekit, InfoPrintsCountsOfTheImportedFolder) {
  TempDir checkout, out;
  testing::write_fake_checkout(checkout.path());
  ImportOptions options;
  options.face_vertices = FakeCheckout::kFaceVertices;
  options.narrow_vertices = FakeCheckout::kNarrowVertices;
  options.identity_count = FakeCheckout::kIdentities;
  options.expression_names = {"browDown_L", "eyeBlink_L", "jawOpen", "mouthClose"};
  options.landmarks = FakeCheckout::landmarks();
  ASSERT_TRUE(import_ict_facekit(checkout.path(), out.path(), options).ok());

  ::testing::internal::CaptureStdout();
  const int code = run({"info", "--facekit", out.path(), "--topology", "full", "--json"});
  const std::string json = ::testing::internal::GetCapturedStdout();

  EXPECT_EQ(code, 0) << json;
  EXPECT_NE(json.find("\"vertices\":20"), std::string::npos) << json;
  EXPECT_NE(json.find("\"polygons\":11"), std::string::npos) << json;
  EXPECT_NE(json.find("\"expressions\":4"), std::string::npos) << json;
  EXPECT_NE(json.find("\"bbox_min_mm\":["), std::string::npos) << json;
}

TEST(CmdFacekit, InfoOnTheSharedFolder) {
  if (testing::shared_dir().empty()) GTEST_SKIP() << "../shared/facekit is absent";

  ::testing::internal::CaptureStdout();
  const int code = run({"info", "--facekit", testing::shared_dir(), "--json"});
  const std::string json = ::testing::internal::GetCapturedStdout();

  EXPECT_EQ(code, 0) << json;
  EXPECT_NE(json.find("\"vertices\":6706"), std::string::npos) << json;
  EXPECT_NE(json.find("\"triangles\":13120"), std::string::npos) << json;
}

TEST(CmdFacekit, InfoOnAMissingFolderFailsAndSaysWhy) {
  ::testing::internal::CaptureStderr();
  const int code = run({"info", "--facekit", "/nonexistent/facekit"});
  const std::string err = ::testing::internal::GetCapturedStderr();

  EXPECT_EQ(code, 1);
  EXPECT_NE(err.find("/nonexistent/facekit"), std::string::npos) << err;
}

TEST(CmdFacekit, TemplateWritesTheNeutralFaceItsExpressionShapesAndTheLicenseBesideThem) {
  if (testing::shared_dir().empty()) GTEST_SKIP() << "../shared/facekit is absent";
  TempDir out;
  ::testing::internal::CaptureStdout();
  const int code = run({"template", "--facekit", testing::shared_dir(), "--out",
                        out.file("template.ply"), "--json"});
  const std::string json = ::testing::internal::GetCapturedStdout();
  ASSERT_EQ(code, 0) << json;
  EXPECT_NE(json.find("\"vertices\":6706"), std::string::npos) << json;

  auto mesh = mesh::read_mesh(out.file("template.ply"));
  ASSERT_TRUE(mesh.ok()) << mesh.error().message();
  auto face = FaceModel::load(testing::shared_dir());
  ASSERT_TRUE(face.ok());
  EXPECT_TRUE(std::equal(mesh->positions.begin(), mesh->positions.end(), face->neutral().begin(),
                         face->neutral().end()))
      << "the neutral face, bit for bit";
  EXPECT_TRUE(std::equal(mesh->triangles.begin(), mesh->triangles.end(), face->triangles().begin(),
                         face->triangles().end()));
  auto shapes = inference::read_expression_basis(out.file("expressions.bin"));
  ASSERT_TRUE(shapes.ok()) << shapes.error().message();
  EXPECT_EQ(shapes->names, face->expression_names());
  ASSERT_EQ(shapes->vertex_count, face->vertex_count());
  for (uint32_t j = 0; j < face->expression_count(); ++j) {
    const auto e = face->expression_basis(j);
    EXPECT_TRUE(std::equal(e.begin(), e.end(), shapes->shape(j).begin())) << shapes->names[j];
  }
  const std::string license = testing::read_text(out.file("LICENSE.facekit"));
  EXPECT_NE(license.find("template.ply (the neutral face) and expressions.bin (the expression "
                         "shapes) are data of the ICT FaceKit"),
            std::string::npos)
      << license;
  EXPECT_NE(license.find("MIT License"), std::string::npos) << license;
}

TEST(CmdFacekit, TemplateOfAFolderWithoutALicenseFailsNamingIt) {
  TempDir checkout, folder, out;
  testing::write_fake_checkout(checkout.path());
  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  write_text(checkout.file("names.txt"), "browDown_L\neyeBlink_L\njawOpen\nmouthClose\n");
  ASSERT_EQ(run({"import", checkout.path(), "--out", folder.path(), "--vertices", "20",
                 "--narrow-vertices", "12", "--identities", "3", "--expressions",
                 checkout.file("names.txt"), "--landmarks", landmarks_file(checkout)}),
            0);
  ASSERT_EQ(std::remove(folder.file("LICENSE").c_str()), 0);  // the import copied the fake one
  const int code = run({"template", "--facekit", folder.path(), "--out", out.file("t.ply")});
  (void)::testing::internal::GetCapturedStdout();
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(code, 1);
  EXPECT_NE(err.find(folder.path() + "/LICENSE: cannot read the face model's license"),
            std::string::npos)
      << err;
}

TEST(CmdFacekit, UnknownSubcommandAndMissingOutAreUsageErrors) {
  ::testing::internal::CaptureStderr();
  const int unknown = run({"explode"});
  const int no_out = run({"import", "/tmp"});
  const int none = run({});
  (void)::testing::internal::GetCapturedStderr();

  EXPECT_EQ(unknown, 2);
  EXPECT_EQ(no_out, 2);
  EXPECT_EQ(none, 2);
}

}  // namespace
}  // namespace mt::facekit
