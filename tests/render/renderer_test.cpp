#include "mt/render/renderer.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "mt/render/camera.h"
#include "mt/render/mesh_source.h"

namespace mt::render {
namespace {

const std::string kFacekit = std::string(MT_SOURCE_DIR) + "/../shared/facekit";

// Pixels that differ from the background colour of their row (the left-most pixel of a
// row with nothing drawn at its edges).
struct Coverage {
  double fraction = 0;
  double centre_x = 0, centre_y = 0;  // mean position of covered pixels, in [0, 1]
};
Coverage coverage(const Image& image) {
  Coverage c;
  std::size_t n = 0;
  for (int y = 0; y < image.height; ++y) {
    const uint8_t* bg = image.pixel(0, y);
    for (int x = 0; x < image.width; ++x) {
      const uint8_t* p = image.pixel(x, y);
      if (std::abs(p[0] - bg[0]) + std::abs(p[1] - bg[1]) + std::abs(p[2] - bg[2]) > 6) {
        ++n;
        c.centre_x += x + 0.5;
        c.centre_y += y + 0.5;
      }
    }
  }
  c.fraction = static_cast<double>(n) / (image.width * image.height);
  if (n > 0) {
    c.centre_x /= n * image.width;
    c.centre_y /= n * image.height;
  }
  return c;
}

double luminance(const uint8_t* p) { return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]; }

class FaceRenderTest : public ::testing::TestWithParam<CameraPreset> {
 protected:
  void SetUp() override {
    if (!std::filesystem::exists(kFacekit + "/neutral.obj"))
      GTEST_SKIP() << "no face data at " << kFacekit;
    auto mesh = read_mesh_file(kFacekit + "/neutral.obj");
    ASSERT_TRUE(mesh.ok()) << mesh.error().to_string();
    face_ = std::move(*mesh);
  }
  MeshData face_;
};

TEST_P(FaceRenderTest, FaceFillsAndIsCentredInTheImage) {
  Renderer sut;
  auto camera = frame_camera(face_.positions, GetParam(), 1.0f);
  ASSERT_TRUE(camera.ok()) << camera.error().to_string();
  Image image;

  ASSERT_TRUE(sut.render(face_.view(), *camera, &image).ok());

  EXPECT_EQ(image.width, 640);
  EXPECT_EQ(image.height, 640);
  const Coverage c = coverage(image);
  EXPECT_GT(c.fraction, 0.20);
  EXPECT_LT(c.fraction, 0.80);
  EXPECT_NEAR(c.centre_x, 0.5, 0.08);
  EXPECT_NEAR(c.centre_y, 0.5, 0.08);
}

TEST_P(FaceRenderTest, FaceIsLitFromTheFront) {
  // The nose tip (largest z) faces the camera in the front view; it must be lit, not black.
  Renderer sut;
  auto camera = frame_camera(face_.positions, GetParam(), 1.0f);
  ASSERT_TRUE(camera.ok());
  Image image;
  ASSERT_TRUE(sut.render(face_.view(), *camera, &image).ok());
  const uint8_t* centre = image.pixel(image.width / 2, image.height / 2);
  EXPECT_GT(luminance(centre), 80.0);
  EXPECT_GT(centre[0], centre[2]) << "skin is redder than it is blue";
}

INSTANTIATE_TEST_SUITE_P(Presets, FaceRenderTest,
                         ::testing::Values(CameraPreset::kFront, CameraPreset::kThreeQuarter),
                         [](const auto& param_info) {
                           return param_info.param == CameraPreset::kFront ? "Front"
                                                                           : "ThreeQuarter";
                         });

// A camera at z = +100 looking at the origin, and a flat-lit renderer: ambient only, so a
// pixel's colour is its vertex colour.
Camera camera_on_z() {
  Camera c;
  c.eye = {0, 0, 100};
  c.target = {0, 0, 0};
  c.fov_y_deg = 40;
  return c;
}
RenderOptions unlit(int size = 64) {
  RenderOptions o;
  o.width = o.height = size;
  o.supersample = 1;
  o.shading.ambient = {1, 1, 1};
  o.shading.key.colour = o.shading.fill.colour = {0, 0, 0};
  o.shading.specular = 0;
  return o;
}

// Two overlapping triangles: "near" at z = 10 (red), "far" at z = -10 (blue).
struct TwoTriangles {
  std::vector<float> positions = {-20, -20, 10,  20, -20, 10,  0,  20, 10,    // near
                                  -20, 20,  -10, 0,  -20, -10, 20, 20, -10};  // far
  std::vector<float> colours = {1, 0, 0, 1, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 1, 0, 0, 1};
};

TEST(RendererTest, NearerTriangleWinsWhateverTheDrawOrder) {
  TwoTriangles scene;
  for (const std::vector<uint32_t>& order :
       {std::vector<uint32_t>{0, 1, 2, 3, 4, 5}, std::vector<uint32_t>{3, 4, 5, 0, 1, 2}}) {
    Renderer sut(unlit());
    Image image;
    ASSERT_TRUE(sut.render({scene.positions, order}, camera_on_z(), &image, scene.colours).ok());
    const uint8_t* centre = image.pixel(32, 32);  // both triangles cover the centre
    EXPECT_GT(centre[0], 200) << "draw order starts with " << order[0];
    EXPECT_LT(centre[2], 30) << "draw order starts with " << order[0];
  }
}

TEST(RendererTest, FarTriangleShowsWhereTheNearOneIsAbsent) {
  TwoTriangles scene;
  const std::vector<uint32_t> triangles = {0, 1, 2, 3, 4, 5};
  Renderer sut(unlit());
  Image image;
  ASSERT_TRUE(sut.render({scene.positions, triangles}, camera_on_z(), &image, scene.colours).ok());
  const uint8_t* top_left = image.pixel(22, 20);  // far triangle only (its top edge is wide)
  EXPECT_GT(top_left[2], 200);
  EXPECT_LT(top_left[0], 30);
}

TEST(RendererTest, SurfaceFacingTheLightIsBrighter) {
  // Two quads side by side: the left faces the camera and the light, the right is turned
  // 60 degrees away from the light about the vertical axis.
  const float c = 0.5f, s = 0.866f;  // cos, sin 60
  const std::vector<float> positions = {
      -30, -10, 0, -10,         -10, 0,       -10,         10, 0,       -30, 10, 0,   // facing
      10,  -10, 0, 10 + 20 * c, -10, -20 * s, 10 + 20 * c, 10, -20 * s, 10,  10, 0};  // turned
  const std::vector<uint32_t> triangles = {0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7};
  RenderOptions options = unlit();
  options.shading.ambient = {0, 0, 0};
  options.shading.albedo = {1, 1, 1};
  options.shading.key = {{0, 0, 1}, {1, 1, 1}};  // light from the camera
  Renderer sut(options);
  Image image;

  ASSERT_TRUE(sut.render({positions, triangles}, camera_on_z(), &image).ok());

  const double facing = luminance(image.pixel(17, 32));
  const double turned = luminance(image.pixel(42, 32));
  EXPECT_GT(facing, 200.0);
  EXPECT_GT(turned, 20.0) << "still lit, at a grazing angle";
  EXPECT_GT(facing, turned + 40.0);
}

TEST(RendererTest, BackSideOfAnOpenSurfaceIsLit) {
  // The same triangle wound both ways must look the same: both sides are drawn and lit.
  const std::vector<float> positions = {-20, -20, 0, 20, -20, 0, 0, 20, 0};
  RenderOptions options = unlit();
  options.shading.ambient = {0, 0, 0};
  options.shading.key = {{0, 0, 1}, {1, 1, 1}};
  Renderer sut(options);
  Image front, back;
  ASSERT_TRUE(sut.render({positions, std::vector<uint32_t>{0, 1, 2}}, camera_on_z(), &front).ok());
  ASSERT_TRUE(sut.render({positions, std::vector<uint32_t>{0, 2, 1}}, camera_on_z(), &back).ok());
  EXPECT_GT(luminance(front.pixel(32, 36)), 100.0);
  ASSERT_EQ(front.rgb.size(), back.rgb.size());
  for (std::size_t i = 0; i < front.rgb.size(); ++i)
    ASSERT_NEAR(front.rgb[i], back.rgb[i], 1) << "byte " << i;
}

TEST(RendererTest, SharedEdgesLeaveNoCracks) {
  // A square of two triangles fully covering the view: no sample may stay background.
  const std::vector<float> positions = {-500, -500, 0, 500, -500, 0, 500, 500, 0, -500, 500, 0};
  const std::vector<uint32_t> triangles = {0, 1, 2, 0, 2, 3};
  const std::vector<float> colours(12, 1.0f);
  RenderOptions options = unlit(37);  // odd size: the diagonal crosses sample centres
  Renderer sut(options);
  Image image;
  ASSERT_TRUE(sut.render({positions, triangles}, camera_on_z(), &image, colours).ok());
  for (std::size_t i = 0; i < image.rgb.size(); ++i) ASSERT_EQ(image.rgb[i], 255) << "byte " << i;
}

TEST(RendererTest, RejectsBadInputAtTheFrontDoor) {
  Renderer sut;
  Image image;
  const std::vector<float> positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const std::vector<uint32_t> out_of_range = {0, 1, 3};
  EXPECT_EQ(sut.render({positions, out_of_range}, camera_on_z(), &image).code(),
            Errc::kInvalidArgument);
  const std::vector<uint32_t> ok = {0, 1, 2};
  const std::vector<float> short_colours = {1, 1, 1};
  EXPECT_EQ(sut.render({positions, ok}, camera_on_z(), &image, short_colours).code(),
            Errc::kInvalidArgument);
  Camera degenerate = camera_on_z();
  degenerate.target = degenerate.eye;
  EXPECT_EQ(sut.render({positions, ok}, degenerate, &image).code(), Errc::kInvalidArgument);
  sut.options().supersample = 9;
  EXPECT_EQ(sut.render({positions, ok}, camera_on_z(), &image).code(), Errc::kInvalidArgument);
}

TEST(RendererTest, VertexNormalsAreAreaWeighted) {
  // Vertex 0 is shared by a large triangle facing +z and a small one facing +x.
  const std::vector<float> positions = {0, 0, 0, 10, 0, 0, 0, 10, 0,  // large, +z
                                        0, 1, 0, 0,  0, 1};           // small, +x
  const std::vector<uint32_t> triangles = {0, 1, 2, 0, 3, 4};
  std::vector<float> normals;
  compute_vertex_normals({positions, triangles}, &normals);
  ASSERT_EQ(normals.size(), positions.size());
  // Weights 100 (+z) and 1 (+x): normalised (1, 0, 100) / |.|.
  EXPECT_NEAR(normals[0], 1 / std::sqrt(10001.0), 1e-5);
  EXPECT_NEAR(normals[2], 100 / std::sqrt(10001.0), 1e-5);
  EXPECT_NEAR(normals[3 * 1 + 2], 1.0, 1e-6);  // vertex 1: large triangle only
}

TEST(RendererTest, HeatmapRunsFromBlueToRed) {
  const std::vector<float> values = {0.0f, 1.0f, 2.0f, std::nanf("")};
  const auto colours = heatmap_colours(values, 0.0f, 1.0f);
  ASSERT_EQ(colours.size(), 12u);
  EXPECT_GT(colours[2], colours[0]);  // lo: blue
  EXPECT_GT(colours[3], colours[5]);  // hi: red
  EXPECT_EQ(std::vector<float>(colours.begin() + 3, colours.begin() + 6),
            std::vector<float>(colours.begin() + 6, colours.begin() + 9));  // clamped
  EXPECT_FLOAT_EQ(colours[9], colours[10]);                                 // NaN: grey
}

TEST(CameraTest, FrontCameraLooksAlongTheFaceForwardAxis) {
  const std::vector<float> box = {-50, -100, 0, 50, 100, 0, 0, 0, 80};
  auto sut = frame_camera(box, CameraPreset::kFront, 1.0f);
  ASSERT_TRUE(sut.ok());
  EXPECT_NEAR(sut->eye.x, sut->target.x, 1e-3);
  EXPECT_NEAR(sut->eye.y, sut->target.y, 1e-3);
  EXPECT_GT(sut->eye.z, 80.0f);
}

TEST(CameraTest, ThreeQuarterCameraIsTurnedTowardTheSubjectsLeft) {
  const std::vector<float> box = {-50, -100, 0, 50, 100, 0, 0, 0, 80};
  auto sut = frame_camera(box, CameraPreset::kThreeQuarter, 1.0f);
  ASSERT_TRUE(sut.ok());
  const Vec3 d = sut->eye - sut->target;
  EXPECT_NEAR(std::atan2(d.x, d.z) * 180 / 3.14159265, kThreeQuarterYawDeg, 0.5);
  EXPECT_NEAR(d.y, 0.0f, 1e-3);  // level
}

TEST(CameraTest, AxesAreConfigurable) {
  // The same box with z up and the face looking toward -y.
  const std::vector<float> box = {-50, 0, -100, 50, 0, 100, 0, -80, 0};
  FramingOptions options;
  options.axes = {{0, 0, 1}, {0, -1, 0}};
  auto sut = frame_camera(box, CameraPreset::kFront, 1.0f, options);
  ASSERT_TRUE(sut.ok());
  EXPECT_LT(sut->eye.y, -80.0f);
  EXPECT_NEAR(sut->up.z, 1.0f, 1e-6);
  options.axes = {{0, 0, 1}, {0, 0, 2}};
  EXPECT_EQ(frame_camera(box, CameraPreset::kFront, 1.0f, options).error().code(),
            Errc::kInvalidArgument);
}

TEST(ImageTest, SideBySidePutsImagesNextToEachOther) {
  Image a(2, 2), b(3, 2);
  a.pixel(1, 1)[0] = 7;
  b.pixel(0, 0)[2] = 9;
  const Image sut = side_by_side(a, b);
  ASSERT_EQ(sut.width, 5);
  ASSERT_EQ(sut.height, 2);
  EXPECT_EQ(sut.pixel(1, 1)[0], 7);
  EXPECT_EQ(sut.pixel(2, 0)[2], 9);
  EXPECT_TRUE(side_by_side(a, Image(2, 3)).empty());
}

}  // namespace
}  // namespace mt::render
