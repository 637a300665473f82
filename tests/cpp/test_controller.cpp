// Controller::step itself, in closed loop on rendered synthetic paths: it converges where the
// Python closed loops converge, and it stops with a status, a zero twist and a reason on frames
// whose tracked points make the view geometry degenerate.
#include "rendered_path.hpp"

#include "vmserv/control/controller.hpp"

#include <gtest/gtest.h>
#include <visp3/core/vpThetaUVector.h>

#include <cmath>

using namespace vmserv;

namespace {

/** Three down-looking views along x at 0.8 m, 0.1 m apart. */
std::vector<vpHomogeneousMatrix> shortRoute() {
  return {test::downPose(0.0, 0.0, 0.8), test::downPose(0.1, 0.0, 0.8), test::downPose(0.2, 0.0, 0.8)};
}

/** The distance [m] and angle [deg] between two camera poses. */
void poseGap(const vpHomogeneousMatrix &a, const vpHomogeneousMatrix &b, double &metres, double &degrees) {
  const vpHomogeneousMatrix d = a.inverse() * b;
  metres = d.getTranslationVector().frobeniusNorm();
  const vpThetaUVector tu(d.getRotationMatrix());
  degrees = std::sqrt(tu[0] * tu[0] + tu[1] * tu[1] + tu[2] * tu[2]) * 180.0 / M_PI;
}

} // namespace

TEST(Controller, ConvergesAlongARenderedPlanarPath) {
  test::RenderedPath scene(test::jitteredGrid(40, 0.9, 11), shortRoute());
  Controller c(scene.path(), ControllerParams{});
  const test::LoopEnd end = test::closedLoop(c, scene, test::downPose(0.0, 0.0, 0.8), 1500);
  EXPECT_TRUE(end.allFinite);
  ASSERT_EQ(end.last.status, ControllerStatus::Converged) << end.last.message << " after " << end.steps;
  double metres = 0.0, degrees = 0.0;
  poseGap(end.wMc, shortRoute().back(), metres, degrees);
  EXPECT_LT(metres, 2e-3);
  EXPECT_LT(degrees, 0.2);
}

TEST(Controller, CollinearTracksStopWithTheGeometryFailing) {
  // every scene point on one line of the plane: whatever the frame, the tracked points are
  // collinear and no collineation is determined
  std::vector<Eigen::Vector3d> line;
  for (int k = 0; k < 120; ++k)
    line.emplace_back(-0.5 + k * 0.01, 0.3 * (-0.5 + k * 0.01), 0.0);
  test::RenderedPath scene(line, shortRoute());
  Controller c(scene.path(), ControllerParams{});
  const test::LoopEnd end = test::closedLoop(c, scene, test::downPose(0.0, 0.0, 0.8), 50);
  EXPECT_EQ(end.last.status, ControllerStatus::CollineationFailed) << end.last.message;
  EXPECT_FALSE(end.last.message.empty());
  EXPECT_TRUE(end.last.twist.allFinite());
  EXPECT_TRUE(end.last.twist.isZero(0.0));
  EXPECT_TRUE(end.stoppedZero);
}

TEST(Controller, ADegenerateViewStopsTheStepWithAReason) {
  // a two-image path whose collineation squashes the image by 1.1e-12: a collineation in pixels,
  // singular in the metric form the decomposition reads; the first step's law needs that view
  test::RenderedPath scene(test::jitteredGrid(40, 0.9, 11), {shortRoute()[0], shortRoute()[1]});
  std::vector<PathImage> images{scene.path().image(0), scene.path().image(1)};
  const Eigen::Matrix3d squash = Eigen::Vector3d(1.0, 1.0, 1.1e-12).asDiagonal();
  Controller c(ImagePathData(images, {squash}, scene.path().camera()), ControllerParams{});
  const test::LoopEnd end = test::closedLoop(c, scene, test::downPose(0.0, 0.0, 0.8), 5);
  EXPECT_EQ(end.steps, 1);
  EXPECT_EQ(end.last.status, ControllerStatus::CollineationFailed) << end.last.message;
  EXPECT_NE(end.last.message.find("singular"), std::string::npos) << end.last.message;
  EXPECT_TRUE(end.last.twist.isZero(0.0));
}
