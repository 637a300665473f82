// The 3D scene renderer: bit-identity with SceneRenderer on floor scenes, and its 3D geometry
// (orientation, occlusion, clipping behind the camera, hidden backs) against projections computed
// here from wMt and wMc with ViSP.
#include "synthetic.hpp"

#include "vmserv/sim/scene3d_renderer.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using namespace vmserv;
using vmserv::test::downPose;
using vmserv::test::toEigen;

namespace {

constexpr unsigned char kBackground = 30;

/** A random smooth-ish texture: noise of period a few texels. */
vpImage<unsigned char> randomTexture(unsigned int h, unsigned int w, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> level(20, 235);
  vpImage<unsigned char> img(h, w);
  for (unsigned int i = 0; i < h; ++i)
    for (unsigned int j = 0; j < w; ++j)
      img[i][j] = static_cast<unsigned char>(level(rng));
  return img;
}

Pose poseOf(double tx, double ty, double tz, double tux, double tuy, double tuz) {
  return toEigen(vpHomogeneousMatrix(tx, ty, tz, tux, tuy, tuz));
}

/** Camera at (x, y, z) looking along world +y, image up = world +z. */
Pose lookingAlongY(double x, double y, double z) {
  return poseOf(x, y, z, -M_PI / 2, 0, 0);
}

/** Fraction of pixels of \p img that differ from \p level by more than 2. */
double fractionNot(const vpImage<unsigned char> &img, unsigned char level) {
  std::size_t n = 0;
  for (unsigned int k = 0; k < img.getSize(); ++k)
    n += std::abs(static_cast<int>(img.bitmap[k]) - level) > 2;
  return static_cast<double>(n) / img.getSize();
}

} // namespace

TEST(Scene3dRenderer, CornersFromPoseFollowTheConventions) {
  // A floor pose [x, y, 0, 0, 0, a]: width along the rotated +x, first row toward the rotated +y.
  const double a = 0.3, w = 0.4, h = 0.3;
  const TextureCorners c = textureCornersFromPose(poseOf(0.5, -0.2, 0, 0, 0, a), w, h);
  const Eigen::Vector3d ex(std::cos(a), std::sin(a), 0), ey(-std::sin(a), std::cos(a), 0), o(0.5, -0.2, 0);
  EXPECT_LT((c.row(0).transpose() - (o - w / 2 * ex + h / 2 * ey)).norm(), 1e-12);
  EXPECT_LT((c.row(1).transpose() - (o + w / 2 * ex + h / 2 * ey)).norm(), 1e-12);
  EXPECT_LT((c.row(2).transpose() - (o + w / 2 * ex - h / 2 * ey)).norm(), 1e-12);
  EXPECT_LT((c.row(3).transpose() - (o - w / 2 * ex - h / 2 * ey)).norm(), 1e-12);
  EXPECT_THROW(textureCornersFromPose(poseOf(0, 0, 0, 0, 0, 0), 0.0, 1.0), InvalidInput);
  EXPECT_THROW(textureCornersFromPose(poseOf(0, 0, 0, 0, 0, 0), 1.0, std::nan("")), InvalidInput);
  Pose skew = Pose::Identity();
  skew(0, 1) = 0.2;
  EXPECT_THROW(textureCornersFromPose(skew, 1.0, 1.0), InvalidInput);
}

TEST(Scene3dRenderer, FloorScenesRenderBitIdenticallyToSceneRenderer) {
  CameraIntrinsics cam;
  SceneRenderer planar;
  Scene3dRenderer r;
  planar.setBackground(kBackground);
  r.setBackground(kBackground);
  const double placements[][4] = {
      {0.0, 0.0, 0.0, 0.40}, {0.25, 0.1, 0.5, 0.30}, {-0.2, -0.15, 1.5707963267948966, 0.35}};
  for (int k = 0; k < 3; ++k) {
    const auto img = randomTexture(150 + 20 * k, 200, 7 + k);
    const double w = placements[k][3], h = w * img.getHeight() / img.getWidth();
    const TextureCorners c =
        textureCornersFromPose(poseOf(placements[k][0], placements[k][1], 0, 0, 0, placements[k][2]), w, h);
    planar.addTexture(img, c);
    r.addTexture(img, c);
  }
  ASSERT_TRUE(r.isPlanar());
  const vpHomogeneousMatrix poses[] = {downPose(0.0, 0.0, 0.8), downPose(0.1, -0.05, 0.6, 0.4, 0.2, -0.1),
                                       downPose(-0.1, 0.1, 0.4, 2.0, 0.35, 0.2)};
  for (const auto &wMc : poses) {
    const auto a = planar.render(toEigen(wMc), cam), b = r.render(toEigen(wMc), cam);
    ASSERT_EQ(a.getSize(), b.getSize());
    EXPECT_EQ(std::memcmp(a.bitmap, b.bitmap, a.getSize()), 0);
    EXPECT_GT(fractionNot(b, kBackground), 0.05);
  }
  // A texture off the floor switches to the depth-tested path.
  r.addTexture(randomTexture(20, 20, 1), textureCornersFromPose(poseOf(0, 0, 0.1, 0, 0, 0), 0.1, 0.1));
  EXPECT_FALSE(r.isPlanar());
}

TEST(Scene3dRenderer, BothRenderersLookUpCornersAndReturnImagesAlike) {
  // the shared look-up (textured_scene.hpp): the corners given, a missing index refused with its
  // name; render() returning the image is the image rendered into a buffer
  SceneRenderer planar;
  Scene3dRenderer r;
  const TextureCorners c = textureCornersFromPose(poseOf(0.1, -0.1, 0, 0, 0, 0.3), 0.4, 0.3);
  const TextureCorners wall = textureCornersFromPose(poseOf(0.0, 1.0, 0.5, M_PI / 2, 0, 0), 0.5, 0.5);
  planar.addTexture(randomTexture(60, 80, 3), c);
  r.addTexture(randomTexture(60, 80, 3), c);
  r.addTexture(randomTexture(40, 40, 4), wall);
  EXPECT_EQ(planar.textureCorners(0), c);
  EXPECT_EQ(r.textureCorners(0), c);
  EXPECT_EQ(r.textureCorners(1), wall);
  for (std::size_t missing : {std::size_t{1}, std::size_t{7}}) {
    try {
      planar.textureCorners(missing);
      ADD_FAILURE() << "no exception for texture " << missing;
    } catch (const InvalidInput &e) {
      EXPECT_EQ(std::string(e.what()),
                "index: texture " + std::to_string(missing) + " does not exist (1 textures)");
    }
  }
  EXPECT_THROW(r.textureCorners(2), InvalidInput);
  CameraIntrinsics cam;
  const Pose wMc = toEigen(downPose(0.05, 0.0, 0.7, 0.2, 0.1, 0.0));
  vpImage<unsigned char> intoPlanar, into3d;
  planar.render(wMc, cam, intoPlanar);
  r.render(wMc, cam, into3d);
  const auto a = planar.render(wMc, cam), b = r.render(wMc, cam);
  ASSERT_EQ(a.getSize(), intoPlanar.getSize());
  ASSERT_EQ(b.getSize(), into3d.getSize());
  EXPECT_EQ(std::memcmp(a.bitmap, intoPlanar.bitmap, a.getSize()), 0);
  EXPECT_EQ(std::memcmp(b.bitmap, into3d.bitmap, b.getSize()), 0);
  EXPECT_GT(fractionNot(a, 128), 0.05);
}

TEST(Scene3dRenderer, WallReadsAsInItsFileSeenFromItsFront) {
  // A wall at y = 1 facing -y (its +z): width along world +x, first row up (world +z).
  CameraIntrinsics cam;
  Scene3dRenderer r;
  r.setBackground(kBackground);
  vpImage<unsigned char> img(300, 400, 220);
  for (unsigned int i = 0; i < 60; ++i)
    for (unsigned int j = 0; j < 60; ++j)
      img[i][j] = 90;
  const Pose wMt = poseOf(0.0, 1.0, 0.5, M_PI / 2, 0, 0);
  r.addTexture(img, textureCornersFromPose(wMt, 0.4, 0.3));
  ASSERT_FALSE(r.isPlanar());
  const vpHomogeneousMatrix wMc(0.0, 0.2, 0.5, -M_PI / 2, 0, 0);
  const auto view = r.render(toEigen(wMc), cam);
  // Centroid of the mark against its centre's projection: 30 mm in from the left and top edges.
  Eigen::Vector2d sum(0, 0);
  int n = 0;
  for (unsigned int i = 0; i < view.getHeight(); ++i)
    for (unsigned int j = 0; j < view.getWidth(); ++j)
      if (std::abs(view[i][j] - 90) <= 10)
        sum += Eigen::Vector2d(j, i), ++n;
  ASSERT_GT(n, 1000);
  const Eigen::Vector3d markWorld(-0.17, 1.0, 0.5 + 0.12);
  const Eigen::Vector2d expected = test::project(cam, wMc, {markWorld}).row(0).transpose();
  EXPECT_LT((sum / n - expected).norm(), 1.0) << (sum / n).transpose() << " vs " << expected.transpose();
  EXPECT_LT(expected.x(), 320.0);
  EXPECT_LT(expected.y(), 240.0);
  // From behind (y = 1.8, looking along -y) the wall's back is not drawn.
  const Pose behind =
      toEigen(vpHomogeneousMatrix(0.0, 1.8, 0.5, 0, 0, 0) * vpHomogeneousMatrix(0, 0, 0, 0, 0, M_PI) *
              vpHomogeneousMatrix(0, 0, 0, -M_PI / 2, 0, 0));
  ASSERT_LT(behind(1, 2), -0.99); // optical axis along world -y
  EXPECT_EQ(fractionNot(r.render(behind, cam), kBackground), 0.0);
}

TEST(Scene3dRenderer, NearerSurfacesHideFartherOnesWhateverTheOrder) {
  CameraIntrinsics cam;
  const vpImage<unsigned char> nearImg(100, 100, 200), farImg(100, 100, 60);
  const TextureCorners nearC = textureCornersFromPose(poseOf(0.05, 1.0, 0.5, M_PI / 2, 0, 0), 0.3, 0.3);
  const TextureCorners farC = textureCornersFromPose(poseOf(-0.05, 1.5, 0.5, M_PI / 2, 0, 0), 0.6, 0.6);
  const Pose wMc = lookingAlongY(0.0, 0.0, 0.5);
  for (bool nearFirst : {true, false}) {
    Scene3dRenderer r;
    r.setBackground(kBackground);
    if (nearFirst)
      r.addTexture(nearImg, nearC), r.addTexture(farImg, farC);
    else
      r.addTexture(farImg, farC), r.addTexture(nearImg, nearC);
    vpImage<unsigned char> view;
    vpImage<int> labels;
    r.render(wMc, cam, view, &labels);
    const int nearLabel = nearFirst ? 0 : 1, farLabel = 1 - nearLabel;
    // Centre of the image: both planes, the near one seen. Away from the near one: the far one.
    EXPECT_EQ(view[240][320], 200);
    EXPECT_EQ(labels[240][320], nearLabel);
    const Eigen::Vector2d farOnly =
        test::project(cam, vpHomogeneousMatrix(0, 0, 0.5, -M_PI / 2, 0, 0), {Eigen::Vector3d(-0.3, 1.5, 0.5)})
            .row(0)
            .transpose();
    const int fu = static_cast<int>(std::lround(farOnly.x())),
              fv = static_cast<int>(std::lround(farOnly.y()));
    EXPECT_EQ(view[fv][fu], 60);
    EXPECT_EQ(labels[fv][fu], farLabel);
    EXPECT_EQ(labels[5][5], -1);
    EXPECT_EQ(view[5][5], kBackground);
  }
}

TEST(Scene3dRenderer, TexturesBehindOrPartlyBehindTheCamera) {
  CameraIntrinsics cam;
  Scene3dRenderer r;
  r.setBackground(kBackground);
  // A long floor strip from y = -2 to y = 2, under a camera at y = 0 looking along +y: the half
  // behind the camera must not show, the half in front fills the lower half of the image.
  r.addTexture(vpImage<unsigned char>(400, 100, 200),
               textureCornersFromPose(poseOf(0.0, 0.0, 0.0, 0, 0, M_PI / 2), 4.0, 1.0));
  // A wall entirely behind the camera, facing it (vpImageSimulator crashes on such a texture).
  r.addTexture(vpImage<unsigned char>(50, 50, 100),
               textureCornersFromPose(poseOf(0.0, -1.0, 0.5, -M_PI / 2, 0, 0), 0.5, 0.5));
  const vpHomogeneousMatrix wMcV(0.0, 0.0, 0.5, -M_PI / 2, 0, 0);
  vpImage<unsigned char> view;
  vpImage<int> labels;
  r.render(toEigen(wMcV), cam, view, &labels);
  // Independent truth per pixel: the ray meets z = 0 in front of the camera at |x| <= 0.5,
  // 0 <= y <= 2 (the strip's half in front).
  const Eigen::Matrix4d M = toEigen(wMcV);
  int checked = 0;
  for (int v = 0; v < 480; v += 3)
    for (int u = 0; u < 640; u += 3) {
      const Eigen::Vector3d d =
          M.topLeftCorner<3, 3>() * Eigen::Vector3d((u - cam.u0) / cam.px, (v - cam.v0) / cam.py, 1);
      const double lambda = d.z() < 0 ? -0.5 / d.z() : -1.0;
      const Eigen::Vector3d X = M.topRightCorner<3, 1>() + lambda * d;
      const bool hit = lambda > 0 && std::abs(X.x()) < 0.5 && X.y() < 2.0;
      const bool clear = lambda <= 0 || std::abs(X.x()) > 0.51 || X.y() > 2.02;
      if (hit && std::abs(X.x()) < 0.49 && X.y() < 1.98) {
        EXPECT_EQ(view[v][u], 200) << u << "," << v;
        EXPECT_EQ(labels[v][u], 0);
        ++checked;
      } else if (clear) {
        EXPECT_EQ(view[v][u], kBackground) << u << "," << v;
        EXPECT_EQ(labels[v][u], -1);
      }
    }
  EXPECT_GT(checked, 1000);
}

TEST(Scene3dRenderer, LabelsOfAFloorSceneLeaveItsImageAndShowTheLaterOfOverlaps) {
  // Two overlapping floor textures: coplanar, so the one added later is seen, by both paths.
  CameraIntrinsics cam;
  const TextureCorners first = textureCornersFromPose(poseOf(0.0, 0.0, 0, 0, 0, 0), 0.3, 0.3);
  const TextureCorners second = textureCornersFromPose(poseOf(0.1, 0.0, 0, 0, 0, 0), 0.3, 0.3);
  const Pose wMc = toEigen(downPose(0.05, 0.0, 0.8));
  Scene3dRenderer floor, lifted;
  floor.setBackground(kBackground);
  lifted.setBackground(kBackground);
  floor.addTexture(vpImage<unsigned char>(100, 100, 200), first);
  floor.addTexture(vpImage<unsigned char>(100, 100, 60), second);
  ASSERT_TRUE(floor.isPlanar());
  // The same two, both 5 cm above the floor: the depth-tested path, the second still on top.
  TextureCorners firstUp = first, secondUp = second;
  firstUp.col(2).setConstant(0.05);
  secondUp.col(2).setConstant(0.05);
  lifted.addTexture(vpImage<unsigned char>(100, 100, 200), firstUp);
  lifted.addTexture(vpImage<unsigned char>(100, 100, 60), secondUp);
  ASSERT_FALSE(lifted.isPlanar());
  const vpImage<unsigned char> plain = floor.render(wMc, cam);
  vpImage<unsigned char> image;
  vpImage<int> labels;
  floor.render(wMc, cam, image, &labels);
  EXPECT_EQ(std::memcmp(plain.bitmap, image.bitmap, plain.getSize()), 0);
  // World x = 0.1 (both textures) is seen at u = 320 + 600 * 0.05 / 0.8; x = -0.1 (first only).
  const int both = 320 + static_cast<int>(std::lround(600 * 0.05 / 0.8));
  const int firstOnly = 320 - static_cast<int>(std::lround(600 * 0.15 / 0.8));
  EXPECT_EQ(image[240][both], 60);
  EXPECT_EQ(labels[240][both], 1);
  EXPECT_EQ(labels[240][firstOnly], 0);
  EXPECT_EQ(labels[20][20], -1);
  vpImage<int> liftedLabels;
  lifted.render(wMc, cam, image, &liftedLabels);
  EXPECT_EQ(image[240][both], 60);
  EXPECT_EQ(liftedLabels[240][both], 1);
  EXPECT_EQ(image[240][firstOnly], 200);
}

TEST(Scene3dRenderer, RejectsBadInput) {
  Scene3dRenderer r;
  TextureCorners skewed = textureCornersFromPose(poseOf(0, 0, 1, 0.3, 0.2, 0), 0.2, 0.1);
  skewed(2, 0) += 0.05;
  EXPECT_THROW(r.addTexture(vpImage<unsigned char>(10, 10), skewed), InvalidInput);
  TextureCorners nan = textureCornersFromPose(poseOf(0, 0, 1, 0.3, 0.2, 0), 0.2, 0.1);
  nan(1, 1) = std::nan("");
  EXPECT_THROW(r.addTexture(vpImage<unsigned char>(10, 10), nan), InvalidInput);
  EXPECT_THROW(
      r.addTexture(vpImage<unsigned char>(1, 10), textureCornersFromPose(Pose::Identity(), 0.2, 0.1)),
      InvalidInput);
  EXPECT_THROW(r.textureCorners(0), InvalidInput);
  Pose bad = Pose::Identity();
  bad(0, 0) = 2.0;
  EXPECT_THROW(r.render(bad, CameraIntrinsics{}), InvalidInput);
  CameraIntrinsics cam;
  cam.width = 0;
  EXPECT_THROW(r.render(Pose::Identity(), cam), InvalidInput);
}
