#pragma once
/** \file structure_view_geometry.hpp
 *  \brief The non-planar view geometry: the current camera's pose cM0 in the path's frame 0, from
 *  the tracked points and their local 3D positions (robust PnP), and from it the pose cMi = cM0 0Mi
 *  of every path image. The pose comes from the points of one image the law works on, from that
 *  image's own depths, whenever N_h of them are tracked (the local structure: the drift of the
 *  chain along the path does not enter the pose to that image, nor, at the end, to the desired
 *  one); from every tracked point otherwise. A path image's points are predicted by projecting
 *  their 3D positions (no homography); the depth ratios are each point's own depth over the
 *  image's median depth d_i; the view to image i is X = [-c t_i / d_i, -theta u(cR_i)], with the
 *  fronto-parallel plane of image i at depth d_i as the "plane" of the laws that hold a view.
 *
 *  Translations and depths are in the path's global scale (its first baseline is 1): every
 *  quantity the laws read is a ratio to a d_i in that same scale, so the scale cancels, and the
 *  laws turn ratios into metres with plane_distance as they do on a planar path.
 */
#include "vmserv/control/image_path.hpp"
#include "vmserv/control/view_geometry.hpp"

#include <optional>
#include <unordered_map>
#include <vector>

namespace vmserv {

/** \brief The parameters of the pose estimation. */
struct StructureGeometryParams {
  int nH = 25;                    ///< an image is direct when this many of its points are PnP inliers
  int minTracked = 8;             ///< inliers the pose needs
  double ransacThresholdPx = 2.0; ///< inlier threshold (reprojection error) [px]
};

/** \brief The current pose to the path from its local 3D points. */
class StructureViewGeometry final : public ViewGeometry {
public:
  /** \brief Throws InvalidInput if \p path has no structure. */
  StructureViewGeometry(const ImagePathData &path, const StructureGeometryParams &params);

  void reset() override;
  void initializeAtStart() override;
  GeometryUpdate update(const TrackSet &tracks, int first, int last) override;
  std::unique_ptr<State> save() const override;
  void restore(const State &saved) override;
  bool known(int /*i*/) const override { return m_cM0.has_value(); }
  bool isDirect(int i) const override { return m_direct.at(i); }
  bool predict(int i, int row, Eigen::Vector2d &pixel) const override;
  /** The homography of the plane through the point, fronto-parallel in image i (at the point's
   *  depth, or at d_i when it has none). */
  std::optional<Eigen::Matrix3d> localWarp(int i, int row) const override;
  std::optional<ViewToImage> viewTo(int i, std::string &why) override;
  /** rho_j = Z_j / d_i, Z_j from the point's 3D position (from image i's depth, else from another
   *  image's), or, for a point with none, where its ray meets image i's fronto-parallel plane. */
  Eigen::VectorXd depthRatios(int i, const std::vector<long> &ids, const Points2 &metric) override;

  /** \brief cMi (the path's scale) of the last estimate, if any. */
  std::optional<Eigen::Matrix4d> pose(int i) const override;
  /** \brief The homography of image i's fronto-parallel plane at d_i (pixels, image i to the
   *  current frame): a planar summary of the view, for figures; empty when unknown. */
  std::optional<Eigen::Matrix3d> collineation(int i) const override;
  /** \brief PnP inliers of the last successful estimate. */
  int numInliers() const { return m_inliers; }

private:
  /** The 3D position (frame 0) of point \p id as PnP uses it: from the nearest image at or
   *  before \p last that holds it with a depth, else any later one. */
  bool positionFor(long id, int last, Eigen::Vector3d &X) const;
  /** Point \p row of image \p i in frame 0: its own depth, else the id's position elsewhere. */
  bool position(int i, int row, Eigen::Vector3d &X) const;

  const ImagePathData &m_path;
  StructureGeometryParams m_params;
  std::optional<Eigen::Matrix4d> m_cM0;
  std::vector<Eigen::Matrix4d> m_0Mi; // inverses of the path's iM0
  std::vector<char> m_direct;
  std::unordered_map<long, std::vector<int>> m_imagesOf; // path images holding an id with a depth
  int m_inliers = 0;
};

} // namespace vmserv
