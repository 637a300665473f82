#pragma once
// A synthetic planar scene with known geometry, built with ViSP: the independent truth the tests
// compare against.
#include "vmserv/types.hpp"

#include <random>

#include <visp3/core/vpHomogeneousMatrix.h>

namespace vmserv::test {

/** World plane z = 0; cameras look down at it from z > 0. */
struct PlanarScene {
  CameraIntrinsics cam;
  std::vector<Eigen::Vector3d> points; // world points on z = 0

  static PlanarScene random(int n, double halfSize, unsigned seed) {
    PlanarScene s;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-halfSize, halfSize);
    for (int i = 0; i < n; ++i)
      s.points.emplace_back(u(rng), u(rng), 0.0);
    return s;
  }
};

/** Camera pose wMc looking down (optical axis along world -z) at (x, y, h), turned by yaw and tilted. */
inline vpHomogeneousMatrix downPose(double x, double y, double h, double yaw = 0.0, double tiltX = 0.0,
                                    double tiltY = 0.0) {
  vpHomogeneousMatrix flip(0, 0, 0, M_PI, 0, 0);
  vpHomogeneousMatrix yawM(0, 0, 0, 0, 0, yaw);
  vpHomogeneousMatrix tilt(0, 0, 0, tiltX, tiltY, 0);
  vpHomogeneousMatrix t(x, y, h, 0, 0, 0);
  return t * yawM * flip * tilt;
}

inline Eigen::Matrix4d toEigen(const vpHomogeneousMatrix &M) {
  Eigen::Matrix4d out;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      out(i, j) = M[i][j];
  return out;
}

/** Pixel projection of world points in camera wMc; pointInFront reports z > 0 for each. */
inline Points2 project(const CameraIntrinsics &cam, const vpHomogeneousMatrix &wMc,
                       const std::vector<Eigen::Vector3d> &pw) {
  const Eigen::Matrix4d cMw = toEigen(wMc.inverse());
  Points2 out(static_cast<Eigen::Index>(pw.size()), 2);
  for (std::size_t i = 0; i < pw.size(); ++i) {
    const Eigen::Vector4d pc = cMw * pw[i].homogeneous();
    out(i, 0) = cam.px * pc.x() / pc.z() + cam.u0;
    out(i, 1) = cam.py * pc.y() / pc.z() + cam.v0;
  }
  return out;
}

/** Depth of world points in camera wMc. */
inline Eigen::VectorXd depths(const vpHomogeneousMatrix &wMc, const std::vector<Eigen::Vector3d> &pw) {
  const Eigen::Matrix4d cMw = toEigen(wMc.inverse());
  Eigen::VectorXd z(static_cast<Eigen::Index>(pw.size()));
  for (std::size_t i = 0; i < pw.size(); ++i)
    z(i) = (cMw * pw[i].homogeneous()).z();
  return z;
}

/** Distance from camera wMc's centre to the plane z = 0, and the plane's unit normal in the camera
 *  frame, oriented so that n^T X = d for plane points X (camera frame). */
inline void planeInCamera(const vpHomogeneousMatrix &wMc, Eigen::Vector3d &n, double &d) {
  const Eigen::Matrix4d cMw = toEigen(wMc.inverse());
  const Eigen::Vector3d nw(0, 0, -1); // from the camera (above) toward the plane
  n = cMw.topLeftCorner<3, 3>() * nw;
  d = wMc[2][3];
}

} // namespace vmserv::test
