#include "vmserv/control/structure_view_geometry.hpp"

#include "vmserv/geometry/collineation.hpp"
#include "vmserv/geometry/pose.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <visp3/core/vpPoint.h>
#include <visp3/vision/vpPose.h>

namespace vmserv {

namespace {

constexpr double kMinDepth = 1e-9; // a point closer than this to the camera plane is not projected

// What update() changes: the pose, which images are direct, the inliers' count.
struct StructureState final : ViewGeometry::State {
  std::optional<Eigen::Matrix4d> cM0;
  std::vector<char> direct;
  int inliers = 0;
};

Eigen::Vector3d transform(const Eigen::Matrix4d &aMb, const Eigen::Vector3d &Xb) {
  return aMb.topLeftCorner<3, 3>() * Xb + aMb.topRightCorner<3, 1>();
}

// Whether the pixels \p p of the points \p rows span the image (the smaller principal spread of
// their centred cloud at least 1e-6 of the larger, the bound the homography's estimation sets on
// its points): points on one line or at one place do not determine a pose.
bool spread(const std::vector<cv::Point2d> &p, const std::vector<int> &rows) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (int k : rows)
    mean += Eigen::Vector2d(p[k].x, p[k].y);
  mean /= static_cast<double>(rows.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (int k : rows) {
    const Eigen::Vector2d d = Eigen::Vector2d(p[k].x, p[k].y) - mean;
    cov += d * d.transpose();
  }
  const Eigen::Vector2d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov).eigenvalues();
  return ev(1) > 0.0 && std::sqrt(std::max(0.0, ev(0)) / ev(1)) >= 1e-6;
}

// The pose cMo of the points X (frame o) seen at pixels p: OpenCV's RANSAC PnP (EPnP on minimal
// samples; its sampler is seeded the same at every call, so runs repeat) for the consensus, then
// ViSP's virtual visual servoing on the inliers for the pose. False when no consensus of at least
// minInliers points is found, or when the inliers' pixels do not span the image.
bool robustPose(const std::vector<cv::Point3d> &X, const std::vector<cv::Point2d> &p,
                const CameraIntrinsics &cam, double thresholdPx, int minInliers, Eigen::Matrix4d &cMo,
                std::vector<int> &inliers) {
  if (static_cast<int>(X.size()) < std::max(minInliers, 6))
    return false;
  const cv::Matx33d K(cam.px, 0.0, cam.u0, 0.0, cam.py, cam.v0, 0.0, 0.0, 1.0);
  cv::Mat rvec, tvec;
  inliers.clear();
  bool ok = false;
  try {
    ok = cv::solvePnPRansac(X, p, K, cv::noArray(), rvec, tvec, false, 200, static_cast<float>(thresholdPx),
                            0.999, inliers, cv::SOLVEPNP_EPNP);
  } catch (const cv::Exception &) {
    return false; // degenerate configuration
  }
  if (!ok || static_cast<int>(inliers.size()) < minInliers || !spread(p, inliers))
    return false;
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  vpHomogeneousMatrix M;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c)
      M[r][c] = R(r, c);
    M[r][3] = tvec.at<double>(r);
  }
  vpPose pose;
  for (int k : inliers) {
    vpPoint P(X[k].x, X[k].y, X[k].z);
    P.set_x((p[k].x - cam.u0) / cam.px);
    P.set_y((p[k].y - cam.v0) / cam.py);
    pose.addPoint(P);
  }
  try {
    pose.computePose(vpPose::VIRTUAL_VS, M);
  } catch (const vpException &) {
    return false;
  }
  cMo = fromVisp(M);
  if (!cMo.allFinite())
    return false;
  // every inlier in front of the camera, else the solution is a mirror one
  for (int k : inliers)
    if (!(transform(cMo, Eigen::Vector3d(X[k].x, X[k].y, X[k].z)).z() > kMinDepth))
      return false;
  return true;
}

} // namespace

StructureViewGeometry::StructureViewGeometry(const ImagePathData &path, const StructureGeometryParams &params)
    : m_path(path)
    , m_params(params) {
  if (!path.hasStructure())
    throw InvalidInput("structure view geometry: the image path has no local 3D structure");
  for (int i = 0; i < path.numImages(); ++i) {
    m_0Mi.push_back(path.pose(i).inverse());
    Eigen::Vector3d X;
    for (std::size_t r = 0; r < path.image(i).ids.size(); ++r)
      if (path.pointInFirstFrame(i, static_cast<int>(r), X))
        m_imagesOf[path.image(i).ids[r]].push_back(i);
  }
  reset();
}

void StructureViewGeometry::reset() {
  m_cM0.reset();
  m_direct.assign(m_path.numImages(), 0);
  m_inliers = 0;
}

void StructureViewGeometry::initializeAtStart() {
  m_cM0 = Eigen::Matrix4d::Identity(); // the first frame is psi_0
  m_direct.assign(m_path.numImages(), 0);
  m_direct[0] = 1;
}

bool StructureViewGeometry::positionFor(long id, int last, Eigen::Vector3d &X) const {
  const auto it = m_imagesOf.find(id);
  if (it == m_imagesOf.end())
    return false;
  const std::vector<int> &in = it->second; // ascending
  int best = -1;
  for (int i : in)
    if (i <= last)
      best = i; // the nearest at or before last
  if (best < 0)
    best = in.front(); // else the first after it
  return m_path.pointInFirstFrame(best, m_path.rowOf(best, id), X);
}

bool StructureViewGeometry::position(int i, int row, Eigen::Vector3d &X) const {
  if (m_path.pointInFirstFrame(i, row, X))
    return true;
  return positionFor(m_path.image(i).ids.at(row), i, X);
}

std::unique_ptr<ViewGeometry::State> StructureViewGeometry::save() const {
  auto s = std::make_unique<StructureState>();
  s->cM0 = m_cM0;
  s->direct = m_direct;
  s->inliers = m_inliers;
  return s;
}

void StructureViewGeometry::restore(const State &saved) {
  const auto &s = dynamic_cast<const StructureState &>(saved);
  m_cM0 = s.cM0;
  m_direct = s.direct;
  m_inliers = s.inliers;
}

GeometryUpdate StructureViewGeometry::update(const TrackSet &tracks, int first, int last) {
  const int N = m_path.last();
  first = std::clamp(first, 0, N);
  last = std::clamp(last, first, N);
  GeometryUpdate out;
  out.outlier.assign(tracks.size(), 0);
  std::vector<cv::Point3d> X;
  std::vector<cv::Point2d> p;
  std::vector<int> member;
  auto collect = [&](int image) { // image's own points (image -1: every track, nearest image first)
    X.clear();
    p.clear();
    member.clear();
    for (std::size_t k = 0; k < tracks.size(); ++k) {
      Eigen::Vector3d P;
      const bool has = image < 0 ? positionFor(tracks.ids[k], last, P)
                                 : m_path.pointInFirstFrame(image, m_path.rowOf(image, tracks.ids[k]), P);
      if (!has)
        continue;
      X.emplace_back(P.x(), P.y(), P.z());
      p.emplace_back(tracks.points[k].x, tracks.points[k].y);
      member.push_back(static_cast<int>(k));
    }
    return static_cast<int>(member.size());
  };
  // The local structure first: the pose from the points of one image the law works on (the one it
  // works toward first), each from that image's own depth, so that the pose to that image does
  // not carry the drift of the chain; from every tracked point when no such image has N_h points
  // with a consensus of at least half of them.
  Eigen::Matrix4d cM0;
  std::vector<int> inliers;
  int source = -1;
  bool found = false;
  for (int i = last; i >= first - 1 && !found; --i) {
    const int image = i >= first ? i : -1;
    const int n = collect(image);
    if (image >= 0 && n < std::max(m_params.nH, m_params.minTracked))
      continue;
    const int need = image >= 0 ? std::max(m_params.minTracked, n / 2) : m_params.minTracked;
    found = robustPose(X, p, m_path.camera(), m_params.ransacThresholdPx, need, cM0, inliers);
    source = image;
  }
  if (!found)
    return out; // numDirect = 0: the previous pose is kept
  std::vector<char> in(member.size(), 0);
  for (int k : inliers)
    in[k] = 1;
  for (std::size_t k = 0; k < member.size(); ++k)
    if (!in[k])
      out.outlier[member[k]] = 1;
  // direct: the image whose points gave the pose, or, from every track, the images with N_h of
  // their own points among the inliers (at least the one with most)
  m_direct.assign(N + 1, 0);
  if (source >= 0) {
    m_direct[source] = 1;
  } else {
    std::vector<int> count(N + 1, 0);
    for (int k : inliers)
      for (int i = 0; i <= N; ++i)
        count[i] += m_path.rowOf(i, tracks.ids[member[k]]) >= 0 ? 1 : 0;
    const int most = static_cast<int>(std::max_element(count.begin(), count.end()) - count.begin());
    for (int i = 0; i <= N; ++i)
      m_direct[i] = (count[i] >= m_params.nH || i == most) ? 1 : 0;
  }
  out.numDirect = static_cast<int>(std::count(m_direct.begin(), m_direct.end(), 1));
  m_cM0 = cM0;
  m_inliers = static_cast<int>(inliers.size());
  return out;
}

std::optional<Eigen::Matrix4d> StructureViewGeometry::pose(int i) const {
  if (!m_cM0)
    return std::nullopt;
  return Eigen::Matrix4d(*m_cM0 * m_0Mi.at(i));
}

bool StructureViewGeometry::predict(int i, int row, Eigen::Vector2d &pixel) const {
  Eigen::Vector3d X;
  if (!m_cM0 || !position(i, row, X))
    return false;
  const Eigen::Vector3d Xc = transform(*m_cM0, X);
  if (!(Xc.z() > kMinDepth))
    return false;
  const CameraIntrinsics &cam = m_path.camera();
  pixel = Eigen::Vector2d(cam.px * Xc.x() / Xc.z() + cam.u0, cam.py * Xc.y() / Xc.z() + cam.v0);
  return pixel.allFinite();
}

std::optional<Eigen::Matrix3d> StructureViewGeometry::localWarp(int i, int row) const {
  const std::optional<Eigen::Matrix4d> cMi = pose(i);
  if (!cMi)
    return std::nullopt;
  double Z = m_path.medianDepth(i);
  const Eigen::VectorXd &depths = m_path.image(i).depths;
  if (row >= 0 && row < depths.size() && std::isfinite(depths(row)))
    Z = depths(row);
  // X_c = R X_i + t and e_z^T X_i = Z on the plane: X_c = (R + t e_z^T / Z) X_i
  Eigen::Matrix3d H = cMi->topLeftCorner<3, 3>();
  H.col(2) += cMi->topRightCorner<3, 1>() / Z;
  const CameraIntrinsics &cam = m_path.camera();
  const Eigen::Matrix3d G = cam.K() * H * cam.Kinv();
  if (!G.allFinite())
    return std::nullopt;
  return G;
}

std::optional<Eigen::Matrix3d> StructureViewGeometry::collineation(int i) const {
  const std::optional<Eigen::Matrix3d> G = localWarp(i, -1);
  if (!G)
    return std::nullopt;
  try {
    return normalizeCollineation(*G);
  } catch (const InvalidInput &) {
    return std::nullopt; // a degenerate pose (the plane seen edge-on): no homography
  }
}

std::optional<ViewToImage> StructureViewGeometry::viewTo(int i, std::string &why) {
  const std::optional<Eigen::Matrix4d> cMi = pose(i);
  if (!cMi) {
    why = "no pose of the current camera to image " + std::to_string(i);
    return std::nullopt;
  }
  const double d = m_path.medianDepth(i);
  const Eigen::Matrix3d R = cMi->topLeftCorner<3, 3>();
  const Eigen::Vector3d t = cMi->topRightCorner<3, 1>();
  ViewToImage v;
  v.partialPose.head<3>() = -t / d;
  v.partialPose.tail<3>() = -thetaU(R);
  v.planeNormal = R.col(2); // image i's optical axis, the normal of its fronto-parallel plane
  v.distanceRatio = 1.0 + v.planeNormal.dot(t) / d;
  const PathImage &im = m_path.image(i);
  const Eigen::Matrix3d Kinv = m_path.camera().Kinv();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int n = 0;
  for (Eigen::Index r = 0; r < im.depths.size(); ++r)
    if (std::isfinite(im.depths(r))) {
      sum += im.depths(r) * (Kinv * Eigen::Vector3d(im.pixels(r, 0), im.pixels(r, 1), 1.0));
      ++n;
    }
  v.centroid = sum / (n * d);
  if (!v.partialPose.allFinite() || !v.centroid->allFinite()) {
    why = "the pose to image " + std::to_string(i) + " is not finite";
    return std::nullopt;
  }
  return v;
}

Eigen::VectorXd StructureViewGeometry::depthRatios(int i, const std::vector<long> &ids,
                                                   const Points2 &metric) {
  const std::optional<Eigen::Matrix4d> cMi = pose(i);
  if (!cMi)
    throw InvalidInput("depth ratios: the pose to image " + std::to_string(i) + " is not known");
  if (static_cast<Eigen::Index>(ids.size()) != metric.rows())
    throw InvalidInput("depth ratios: ids and points differ in number");
  requireFinite(metric, "points");
  const double d = m_path.medianDepth(i);
  const Eigen::Vector3d n = cMi->block<3, 1>(0, 2);
  const double ratio = 1.0 + n.dot(cMi->topRightCorner<3, 1>()) / d;
  Eigen::VectorXd rho(metric.rows());
  for (Eigen::Index j = 0; j < metric.rows(); ++j) {
    const int row = m_path.rowOf(i, ids[j]);
    Eigen::Vector3d X;
    const bool has = row >= 0 ? position(i, row, X) : positionFor(ids[j], i, X);
    if (has)
      rho(j) = transform(*m_cM0, X).z() / d;
    else // where its ray meets image i's fronto-parallel plane at d_i
      rho(j) = ratio / n.dot(Eigen::Vector3d(metric(j, 0), metric(j, 1), 1.0));
    if (!(rho(j) > 0.0) || !std::isfinite(rho(j))) {
      std::ostringstream os;
      os << "depth ratios: point " << ids[j] << " lies behind the camera (rho = " << rho(j) << ")";
      throw InvalidInput(os.str());
    }
  }
  return rho;
}

} // namespace vmserv
