#include "vmserv/control/image_path.hpp"

#include "vmserv/geometry/collineation.hpp"
#include "vmserv/geometry/pose.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace vmserv {

ImagePathData::ImagePathData(std::vector<PathImage> images, std::vector<Eigen::Matrix3d> consecutiveG,
                             CameraIntrinsics cam)
    : m_images(std::move(images))
    , m_G(std::move(consecutiveG))
    , m_cam(cam) {
  index();
  for (std::size_t i = 0; i < m_images.size(); ++i)
    if (m_images[i].depths.size() != 0)
      throw InvalidInput("image path: image " + std::to_string(i) +
                         " has depths but the path has no poses (a structure needs both)");
}

ImagePathData::ImagePathData(std::vector<PathImage> images, std::vector<Eigen::Matrix3d> consecutiveG,
                             CameraIntrinsics cam, std::vector<Eigen::Matrix4d> poses)
    : m_images(std::move(images))
    , m_G(std::move(consecutiveG))
    , m_cam(cam)
    , m_poses(std::move(poses)) {
  index();
  indexStructure();
}

void ImagePathData::indexStructure() {
  const std::size_t n = m_images.size();
  if (m_poses.size() != n) {
    std::ostringstream os;
    os << "image path: structure: " << n << " images need " << n << " poses iM0, got " << m_poses.size();
    throw InvalidInput(os.str());
  }
  for (std::size_t i = 0; i < n; ++i)
    requireRigid(m_poses[i], "image path: structure: poses[" + std::to_string(i) + "]");
  if (!m_poses[0].isIdentity(1e-9))
    throw InvalidInput("image path: structure: poses[0] (0M0) must be the identity");
  m_points0.resize(n);
  m_medianDepth.resize(n);
  const Eigen::Matrix3d Kinv = m_cam.Kinv();
  for (std::size_t i = 0; i < n; ++i) {
    const PathImage &im = m_images[i];
    const std::string what = "image path: structure: depths[" + std::to_string(i) + "]";
    if (im.depths.size() != im.pixels.rows()) {
      std::ostringstream os;
      os << what << ": expected " << im.pixels.rows() << " depths (one a point), got " << im.depths.size();
      throw InvalidInput(os.str());
    }
    const Eigen::Matrix4d M = m_poses[i].inverse(); // 0Mi
    m_points0[i].resize(im.pixels.rows(), 3);
    std::vector<double> finite;
    for (Eigen::Index r = 0; r < im.pixels.rows(); ++r) {
      const double Z = im.depths(r);
      if (std::isnan(Z)) {
        m_points0[i].row(r).setConstant(std::numeric_limits<double>::quiet_NaN());
        continue;
      }
      if (!std::isfinite(Z) || !(Z > 0.0)) {
        std::ostringstream os;
        os << what << ": depth " << r << " is " << Z << " (a depth is positive and finite, or NaN)";
        throw InvalidInput(os.str());
      }
      const Eigen::Vector3d Xi = Z * (Kinv * Eigen::Vector3d(im.pixels(r, 0), im.pixels(r, 1), 1.0));
      m_points0[i].row(r) = (M.topLeftCorner<3, 3>() * Xi + M.topRightCorner<3, 1>()).transpose();
      finite.push_back(Z);
    }
    if (finite.size() < 4) {
      std::ostringstream os;
      os << what << ": only " << finite.size() << " points have a depth (at least 4 are needed)";
      throw InvalidInput(os.str());
    }
    std::nth_element(finite.begin(), finite.begin() + finite.size() / 2, finite.end());
    m_medianDepth[i] = finite[finite.size() / 2];
  }
}

bool ImagePathData::pointInFirstFrame(int i, int row, Eigen::Vector3d &X) const {
  if (!hasStructure())
    return false;
  const Eigen::MatrixXd &P = m_points0.at(i);
  if (row < 0 || row >= P.rows() || std::isnan(P(row, 0)))
    return false;
  X = P.row(row).transpose();
  return true;
}

void ImagePathData::index() {
  m_cam.validate();
  if (m_images.size() < 2)
    throw InvalidInput("image path: needs at least 2 images (initial and desired)");
  if (m_G.size() + 1 != m_images.size()) {
    std::ostringstream os;
    os << "image path: " << m_images.size() << " images need " << m_images.size() - 1
       << " collineations, got " << m_G.size();
    throw InvalidInput(os.str());
  }
  m_rows.resize(m_images.size());
  for (std::size_t i = 0; i < m_images.size(); ++i) {
    const PathImage &im = m_images[i];
    if (static_cast<std::size_t>(im.pixels.rows()) != im.ids.size()) {
      std::ostringstream os;
      os << "image path: image " << i << " has " << im.pixels.rows() << " points but " << im.ids.size()
         << " ids";
      throw InvalidInput(os.str());
    }
    requireFinite(im.pixels, "image path: points of image " + std::to_string(i));
    if (!im.grey.empty() &&
        (im.grey.type() != CV_8UC1 || im.grey.cols != m_cam.width || im.grey.rows != m_cam.height)) {
      std::ostringstream os;
      os << "image path: image " << i << " is not a " << m_cam.width << "x" << m_cam.height << " grey image";
      throw InvalidInput(os.str());
    }
    for (std::size_t r = 0; r < im.ids.size(); ++r)
      if (!m_rows[i].emplace(im.ids[r], static_cast<int>(r)).second) {
        std::ostringstream os;
        os << "image path: image " << i << " repeats point id " << im.ids[r];
        throw InvalidInput(os.str());
      }
  }
  for (std::size_t i = 0; i < m_G.size(); ++i)
    m_G[i] = normalizeCollineation(m_G[i]); // throws on non-finite or singular
  for (std::size_t i = 0; i < m_images.size(); ++i)
    for (long id : m_images[i].ids) {
      m_last[id] = static_cast<int>(i); // images in order: the last assignment is the last image
      m_holders[id].push_back(static_cast<int>(i));
      m_pointOf.emplace(id, static_cast<int>(m_pointOf.size()));
    }
  m_rowPoint.resize(m_images.size());
  m_rowLast.resize(m_images.size());
  for (std::size_t i = 0; i < m_images.size(); ++i)
    for (long id : m_images[i].ids) {
      m_rowPoint[i].push_back(m_pointOf.at(id));
      m_rowLast[i].push_back(m_last.at(id));
    }
  m_matching.resize(m_G.size());
  for (std::size_t i = 0; i < m_G.size(); ++i) {
    for (long id : m_images[i].ids)
      if (m_rows[i + 1].count(id))
        m_matching[i].push_back(id);
    std::sort(m_matching[i].begin(), m_matching[i].end());
  }
}

Eigen::Matrix3d ImagePathData::between(int i, int k) const {
  if (i == k)
    return Eigen::Matrix3d::Identity();
  Eigen::Matrix3d out = Eigen::Matrix3d::Identity();
  if (i < k) {
    for (int l = i; l < k; ++l)
      out = out * m_G.at(l);
  } else {
    for (int l = i - 1; l >= k; --l)
      out = out * m_G.at(l).inverse();
  }
  return normalizeCollineation(out);
}

int ImagePathData::rowOf(int i, long id) const {
  const auto &m = m_rows.at(i);
  const auto it = m.find(id);
  return it == m.end() ? -1 : it->second;
}

} // namespace vmserv
