#pragma once
// A synthetic image path over a planar scene, with the true collineations and poses (ViSP): the
// truth the stage tests compare against.
#include "synthetic.hpp"

#include "vmserv/control/image_path.hpp"
#include "vmserv/control/track_set.hpp"

#include <visp3/core/vpThetaUVector.h>

namespace vmserv::test {

/** The true pixel collineation aGb (p_a ~ aGb p_b) of the plane z = 0 between cameras wMa, wMb. */
inline Eigen::Matrix3d trueCollineation(const CameraIntrinsics &cam, const vpHomogeneousMatrix &wMa,
                                        const vpHomogeneousMatrix &wMb) {
  const Eigen::Matrix4d aMb = toEigen(wMa.inverse() * wMb);
  Eigen::Vector3d nb;
  double db;
  planeInCamera(wMb, nb, db);
  const Eigen::Matrix3d H = aMb.topLeftCorner<3, 3>() + aMb.topRightCorner<3, 1>() * nb.transpose() / db;
  const Eigen::Matrix3d G = cam.K() * H * cam.Kinv();
  return G / G.norm();
}

/** X = [-(atb / d_b), -theta u(aRb)] of camera wMa to camera wMb, from the poses. */
inline Vector6 truePartialPose(const vpHomogeneousMatrix &wMa, const vpHomogeneousMatrix &wMb) {
  const vpHomogeneousMatrix aMb = wMa.inverse() * wMb;
  Eigen::Vector3d nb;
  double db;
  planeInCamera(wMb, nb, db);
  const vpThetaUVector tu(aMb.getRotationMatrix());
  Vector6 X;
  X << -aMb[0][3] / db, -aMb[1][3] / db, -aMb[2][3] / db, -tu[0], -tu[1], -tu[2];
  return X;
}

/** Exact tracks of the points of \p now (an image's view of the scene) that path image \p source
 *  holds, each marked as coming from that image. */
inline TrackSet tracksOf(const PathImage &now, const ImagePathData &path, int source) {
  TrackSet t;
  for (std::size_t k = 0; k < now.ids.size(); ++k)
    if (path.rowOf(source, now.ids[k]) >= 0)
      t.add(now.ids[k],
            cv::Point2f(static_cast<float>(now.pixels(static_cast<Eigen::Index>(k), 0)),
                        static_cast<float>(now.pixels(static_cast<Eigen::Index>(k), 1))),
            source);
  return t;
}

/** A path through the views \p poses: each image holds the scene points it sees (ids = their index). */
struct SyntheticPath {
  PlanarScene scene;
  std::vector<vpHomogeneousMatrix> poses;
  ImagePathData path;

  SyntheticPath(const PlanarScene &s, const std::vector<vpHomogeneousMatrix> &views)
      : scene(s)
      , poses(views) {
    std::vector<PathImage> images;
    for (const vpHomogeneousMatrix &wMc : poses)
      images.push_back(imageAt(wMc, 0.0));
    std::vector<Eigen::Matrix3d> G;
    for (std::size_t i = 0; i + 1 < poses.size(); ++i)
      G.push_back(trueCollineation(scene.cam, poses[i], poses[i + 1]));
    path = ImagePathData(std::move(images), std::move(G), scene.cam);
  }

  /** The scene points seen from wMc at least \p marginPx inside the image. */
  PathImage imageAt(const vpHomogeneousMatrix &wMc, double marginPx) const {
    const Points2 p = project(scene.cam, wMc, scene.points);
    PathImage im;
    std::vector<Eigen::Vector2d> kept;
    for (Eigen::Index j = 0; j < p.rows(); ++j)
      if (p(j, 0) >= marginPx && p(j, 0) <= scene.cam.width - 1 - marginPx && p(j, 1) >= marginPx &&
          p(j, 1) <= scene.cam.height - 1 - marginPx) {
        kept.emplace_back(p(j, 0), p(j, 1));
        im.ids.push_back(static_cast<long>(j));
      }
    im.pixels.resize(static_cast<Eigen::Index>(kept.size()), 2);
    for (std::size_t k = 0; k < kept.size(); ++k)
      im.pixels.row(static_cast<Eigen::Index>(k)) = kept[k].transpose();
    return im;
  }

  /** Exact tracks in camera wMc: the points of path image \p source it sees (source = that image). */
  TrackSet tracksAt(const vpHomogeneousMatrix &wMc, int source, double marginPx = 0.0) const {
    return tracksOf(imageAt(wMc, marginPx), path, source);
  }
};

/** Transfer error [px], largest over a grid of the image, between two pixel collineations. */
inline double transferGap(const Eigen::Matrix3d &A, const Eigen::Matrix3d &B) {
  double worst = 0.0;
  for (double u = 0; u < 640; u += 80)
    for (double v = 0; v < 480; v += 80) {
      const Eigen::Vector3d a = A * Eigen::Vector3d(u, v, 1), b = B * Eigen::Vector3d(u, v, 1);
      worst = std::max(worst, (a.hnormalized() - b.hnormalized()).norm());
    }
  return worst;
}

/** A straight route of down-looking views along x at 0.8 m. */
inline std::vector<vpHomogeneousMatrix> routeAlongX(int n, double step) {
  std::vector<vpHomogeneousMatrix> v;
  for (int i = 0; i < n; ++i)
    v.push_back(downPose(step * i, 0.0, 0.8));
  return v;
}

} // namespace vmserv::test
