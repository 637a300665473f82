#include "vmserv/control/image_path.hpp"

#include "vmserv/geometry/collineation.hpp"

#include <algorithm>
#include <sstream>

namespace vmserv {

ImagePathData::ImagePathData(std::vector<PathImage> images, std::vector<Eigen::Matrix3d> consecutiveG,
                             CameraIntrinsics cam)
    : m_images(std::move(images))
    , m_G(std::move(consecutiveG))
    , m_cam(cam) {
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
