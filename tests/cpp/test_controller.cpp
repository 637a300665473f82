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
  EXPECT_EQ(end.last.status, ControllerStatus::GeometryFailed) << end.last.message;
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
  EXPECT_EQ(end.last.status, ControllerStatus::GeometryFailed) << end.last.message;
  EXPECT_NE(end.last.message.find("singular"), std::string::npos) << end.last.message;
  EXPECT_TRUE(end.last.twist.isZero(0.0));
}

TEST(Controller, TheEstimateTriedBeforeThePhotometricCheckIsTheOneAfterIt) {
  // The controller estimates the view geometry alongside the tracker's photometric check, on the
  // tracks before it, and keeps that estimate when the check drops none (else it restores the
  // geometry and estimates again). A tracking noise of 1e-9 px changes no track (single-precision
  // pixels) but turns that off: the geometry is then estimated after the check only. Both must
  // give the same steps, bit for bit, also while part of the view is inverted (its tracks fail
  // the check) and after.
  test::RenderedPath scene(test::jitteredGrid(40, 0.9, 11), shortRoute());
  ControllerParams quiet;
  quiet.trackingNoisePx = 1e-9;
  Controller early(scene.path(), ControllerParams{}), after(scene.path(), quiet);
  SimulatedCamera camera(test::toEigen(test::downPose(0.0, 0.0, 0.8)));
  int differing = 0, lossSteps = 0;
  for (int k = 0; k < 90; ++k) {
    cv::Mat frame = scene.render(toVisp(camera.pose())).clone();
    if (k >= 20 && k < 35) { // a patch of the view inverted: its tracks no longer match
      cv::Mat patch = frame(cv::Rect(380, 120, 160, 160));
      cv::bitwise_not(patch, patch);
    }
    const StepResult a = early.step(frame.data, frame.cols, frame.rows, frame.step);
    const StepResult b = after.step(frame.data, frame.cols, frame.rows, frame.step);
    ASSERT_EQ(a.status, b.status) << "step " << k << ": " << a.message << " / " << b.message;
    differing += (a.twist != b.twist || a.numTracked != b.numTracked || a.numLost != b.numLost ||
                  a.numGeometryOutliers != b.numGeometryOutliers)
                     ? 1
                     : 0;
    lossSteps += a.numLost > 0 ? 1 : 0;
    if (test::stops(a.status))
      break;
    camera.applyTwist(a.twist, early.params().dt);
  }
  EXPECT_EQ(differing, 0);
  EXPECT_GT(lossSteps, 0); // the check dropped tracks on some steps
}

TEST(Controller, TheRobotIsCheckedBeforeItIsSetAndItsVelocitiesGiveTheTwist) {
  test::RenderedPath scene(test::jitteredGrid(40, 0.9, 11), shortRoute());
  Controller c(scene.path(), ControllerParams{});
  const Eigen::Matrix<double, 6, 6> I = Eigen::Matrix<double, 6, 6>::Identity();
  // a unicycle's kind with a 6-DOF eJe is refused, and the controller keeps its camera laws
  EXPECT_THROW(c.setRobotJacobian(I, Eigen::MatrixXd::Identity(6, 6), Vector6::Ones(), RobotKind::Unicycle),
               InvalidInput);
  cv::Mat frame = scene.render(shortRoute()[0]).clone();
  StepResult r = c.step(frame.data, frame.cols, frame.rows, frame.step);
  EXPECT_FALSE(test::stops(r.status)) << r.message;
  EXPECT_EQ(r.robotVelocity.size(), 0);
  // a generic robot moving the camera in 6 DOF: qdot is the twist, within its bounds
  c.setRobotJacobian(I, Eigen::MatrixXd::Identity(6, 6), Vector6::Constant(0.05));
  frame = scene.render(shortRoute()[0]).clone();
  r = c.step(frame.data, frame.cols, frame.rows, frame.step);
  EXPECT_FALSE(test::stops(r.status)) << r.message;
  ASSERT_EQ(r.robotVelocity.size(), 6);
  EXPECT_LT((r.twist - r.robotVelocity).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE(r.robotVelocity.cwiseAbs().maxCoeff(), 0.05 + 1e-12);
  EXPECT_GT(r.twist.norm(), 0.0);
  c.clearRobotJacobian();
  r = c.step(frame.data, frame.cols, frame.rows, frame.step);
  EXPECT_EQ(r.robotVelocity.size(), 0);
}
