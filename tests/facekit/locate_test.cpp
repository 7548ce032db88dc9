// find_facekit_dir(): explicit path, then MT_FACEKIT, then the folder beside the sources.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <optional>

#include "facekit_test_util.h"
#include "mt/facekit/face_model.h"

namespace mt::facekit {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;
using testing::write_text;

// Sets (or unsets) MT_FACEKIT for one test and restores it afterwards.
class FindFacekitDir : public ::testing::Test {
 protected:
  void SetUp() override {
    if (const char* v = std::getenv("MT_FACEKIT")) saved_ = v;
    ::unsetenv("MT_FACEKIT");
    write_text(a_.file("manifest.json"), "{}");
    write_text(b_.file("manifest.json"), "{}");
  }
  void TearDown() override {
    if (saved_)
      ::setenv("MT_FACEKIT", saved_->c_str(), 1);
    else
      ::unsetenv("MT_FACEKIT");
  }
  static std::string canonical(const std::string& p) { return fs::canonical(p).string(); }
  std::optional<std::string> saved_;
  TempDir a_, b_;
};

TEST_F(FindFacekitDir, ExplicitPathWinsOverTheEnvironment) {
  ::setenv("MT_FACEKIT", b_.path().c_str(), 1);

  const auto sut = find_facekit_dir(a_.path());

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(*sut, canonical(a_.path()));
}

TEST_F(FindFacekitDir, EnvironmentWinsOverTheDefault) {
  ::setenv("MT_FACEKIT", b_.path().c_str(), 1);

  const auto sut = find_facekit_dir("");

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(*sut, canonical(b_.path()));
}

TEST_F(FindFacekitDir, ExplicitPathWithoutManifestFailsWithoutFallingBack) {
  ::setenv("MT_FACEKIT", b_.path().c_str(), 1);
  TempDir no_manifest;

  const auto sut = find_facekit_dir(no_manifest.path());

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find(no_manifest.path()), std::string::npos);
  EXPECT_NE(sut.error().message().find("manifest.json"), std::string::npos);
}

TEST_F(FindFacekitDir, BadEnvironmentValueIsNamedInTheError) {
  ::setenv("MT_FACEKIT", "/nonexistent/facekit", 1);

  const auto sut = find_facekit_dir("");

  ASSERT_FALSE(sut.ok());
  EXPECT_NE(sut.error().message().find("MT_FACEKIT=/nonexistent/facekit"), std::string::npos)
      << sut.error().message();
}

TEST_F(FindFacekitDir, EmptyEnvironmentValueCountsAsUnset) {
  ::setenv("MT_FACEKIT", "", 1);

  const auto with_empty = find_facekit_dir("");
  ::unsetenv("MT_FACEKIT");
  const auto unset = find_facekit_dir("");

  EXPECT_EQ(with_empty.ok(), unset.ok());
}

TEST_F(FindFacekitDir, DefaultIsTheSharedFolderBesideTheSources) {
  const auto sut = find_facekit_dir("");

  if (!sut.ok()) {
    // Absent data: the error lists what was tried.
    EXPECT_NE(sut.error().message().find("shared/facekit"), std::string::npos);
    EXPECT_NE(sut.error().message().find("MT_FACEKIT"), std::string::npos);
    GTEST_SKIP() << "../shared/facekit is absent: " << sut.error().message();
  }
  EXPECT_EQ(fs::path(*sut).filename(), "facekit");
  EXPECT_EQ(fs::path(*sut).parent_path().filename(), "shared");
  EXPECT_TRUE(fs::is_regular_file(fs::path(*sut) / "manifest.json"));
}

}  // namespace
}  // namespace mt::facekit
