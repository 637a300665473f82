#pragma once
/** \file image_path.hpp
 *  \brief The image path as the controller sees it: N + 1 images psi_0 (initial) ... psi_N
 *  (desired), each with its interest points (pixels) and global point ids that chain along the
 *  path, and the N consecutive pixel homographies iG_{i+1} (p_i ~ iG_{i+1} p_{i+1}).
 */
#include "vmserv/types.hpp"

#include <opencv2/core.hpp>

#include <unordered_map>
#include <vector>

namespace vmserv {

/** \brief One image of the path: I_i, its points and their ids. */
struct PathImage {
  Points2 pixels;        ///< N_i x 2, pixels
  std::vector<long> ids; ///< N_i global point ids, unique within the image
  cv::Mat grey;          ///< the image itself (CV_8UC1), optional: used to refine reprojected points
};

/** \brief The image path with lookup tables built once. */
class ImagePathData {
public:
  ImagePathData() = default;
  /** \brief Validates and indexes the path; throws InvalidInput naming the fault. */
  ImagePathData(std::vector<PathImage> images, std::vector<Eigen::Matrix3d> consecutiveG,
                CameraIntrinsics cam);

  int numImages() const { return static_cast<int>(m_images.size()); }
  /** \brief Index of the desired image, N. */
  int last() const { return numImages() - 1; }
  const PathImage &image(int i) const { return m_images.at(i); }
  const CameraIntrinsics &camera() const { return m_cam; }
  /** \brief iG_{i+1}, pixels. */
  const Eigen::Matrix3d &consecutive(int i) const { return m_G.at(i); }
  /** \brief iG_k (pixels) for any i, k (products of consecutive homographies or their inverses). */
  Eigen::Matrix3d between(int i, int k) const;
  /** \brief Row of point \p id in image \p i, or -1. */
  int rowOf(int i, long id) const;
  /** \brief The last path image that holds point \p id (-1 if none). */
  int lastImageOf(long id) const {
    const auto it = m_last.find(id);
    return it == m_last.end() ? -1 : it->second;
  }
  /** \brief The path images that hold point \p id, in order (empty if none). */
  const std::vector<int> &imagesOf(long id) const {
    static const std::vector<int> none;
    const auto it = m_holders.find(id);
    return it == m_holders.end() ? none : it->second;
  }
  /** \brief Ids of M_i, the points matched between psi_i and psi_{i+1}. */
  const std::vector<long> &matchingSet(int i) const { return m_matching.at(i); }

private:
  std::vector<PathImage> m_images;
  std::vector<Eigen::Matrix3d> m_G;
  CameraIntrinsics m_cam;
  std::vector<std::unordered_map<long, int>> m_rows;
  std::vector<std::vector<long>> m_matching;
  std::unordered_map<long, int> m_last;
  std::unordered_map<long, std::vector<int>> m_holders;
};

} // namespace vmserv
