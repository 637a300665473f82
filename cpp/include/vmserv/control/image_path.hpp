#pragma once
/** \file image_path.hpp
 *  \brief The image path as the controller sees it: N + 1 images psi_0 (initial) ... psi_N
 *  (desired), each with its interest points (pixels) and global point ids that chain along the
 *  path, and the N consecutive pixel homographies iG_{i+1} (p_i ~ iG_{i+1} p_{i+1}). A path
 *  through a non-planar scene may also carry its local 3D structure: the pose iM0 of every image
 *  (image 0's camera frame in image i's, translations in the path's global scale) and the depth of
 *  every point in its own image's frame (same scale, NaN where it was not reconstructed).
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
  /// N_i depths Z of the points in this image's frame (the path's scale; NaN: not reconstructed),
  /// empty when the path has no structure
  Eigen::VectorXd depths;
};

/** \brief The image path with lookup tables built once. */
class ImagePathData {
public:
  ImagePathData() = default;
  /** \brief Validates and indexes the path; throws InvalidInput naming the fault. */
  ImagePathData(std::vector<PathImage> images, std::vector<Eigen::Matrix3d> consecutiveG,
                CameraIntrinsics cam);
  /** \brief A path with its local 3D structure: \p poses holds iM0 for every image (poses[0] the
   *  identity), and every image its depths (PathImage::depths, at least 4 of them finite and
   *  positive). Throws InvalidInput naming the fault. */
  ImagePathData(std::vector<PathImage> images, std::vector<Eigen::Matrix3d> consecutiveG,
                CameraIntrinsics cam, std::vector<Eigen::Matrix4d> poses);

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
  /** \brief The number of distinct points of the path. */
  int numPoints() const { return static_cast<int>(m_pointOf.size()); }
  /** \brief The index (0 .. numPoints() - 1) of point \p id among the path's points, or -1. */
  int pointIndex(long id) const {
    const auto it = m_pointOf.find(id);
    return it == m_pointOf.end() ? -1 : it->second;
  }
  /** \brief The index among the path's points of point \p row of image \p i. */
  int pointOfRow(int i, int row) const { return m_rowPoint[i][row]; }
  /** \brief lastImageOf() the point of row \p row of image \p i. */
  int lastImageOfRow(int i, int row) const { return m_rowLast[i][row]; }
  /** \brief The path images that hold point \p id, in order (empty if none). */
  const std::vector<int> &imagesOf(long id) const {
    static const std::vector<int> none;
    const auto it = m_holders.find(id);
    return it == m_holders.end() ? none : it->second;
  }
  /** \brief Ids of M_i, the points matched between psi_i and psi_{i+1}. */
  const std::vector<long> &matchingSet(int i) const { return m_matching.at(i); }

  /** \brief Whether the path carries its local 3D structure (poses and depths). */
  bool hasStructure() const { return !m_poses.empty(); }
  /** \brief iM0: image 0's camera frame in image i's (the path's scale); needs hasStructure(). */
  const Eigen::Matrix4d &pose(int i) const { return m_poses.at(i); }
  /** \brief Point \p row of image \p i in image 0's frame (the path's scale), from its depth;
   *  false when it has none (no structure, or NaN depth). */
  bool pointInFirstFrame(int i, int row, Eigen::Vector3d &X) const;
  /** \brief The median depth of image \p i's reconstructed points in its own frame: its distance
   *  to the scene, the d_i of the depth ratios (the path's scale); needs hasStructure(). */
  double medianDepth(int i) const { return m_medianDepth.at(i); }

private:
  std::vector<PathImage> m_images;
  std::vector<Eigen::Matrix3d> m_G;
  CameraIntrinsics m_cam;
  std::vector<std::unordered_map<long, int>> m_rows;
  std::vector<std::vector<long>> m_matching;
  std::unordered_map<long, int> m_last;
  std::unordered_map<long, std::vector<int>> m_holders;
  std::unordered_map<long, int> m_pointOf;  // id -> index among the path's points
  std::vector<std::vector<int>> m_rowPoint; // per image and row: the point's index
  std::vector<std::vector<int>> m_rowLast;  // per image and row: the point's last image
  std::vector<Eigen::Matrix4d> m_poses;     // iM0, empty without structure
  std::vector<Eigen::MatrixXd> m_points0;   // per image, N_i x 3 points in frame 0 (NaN rows: none)
  std::vector<double> m_medianDepth;        // per image

  void index();
  void indexStructure();
};

} // namespace vmserv
