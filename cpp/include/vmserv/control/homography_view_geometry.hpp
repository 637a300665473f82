#pragma once
/** \file homography_view_geometry.hpp
 *  \brief The planar view geometry: the current collineations tG_i (pixels, p_t ~ tG_i p_i) of
 *  Section III.B. Direct where card(V_i) >= N_h (RANSAC on image i's tracked points), composed
 *  along the path from the nearest direct one otherwise (eq. 4), and a fallback when no image has
 *  N_h points: every track transferred into the image with the most, one estimate from all.
 */
#include "vmserv/control/image_path.hpp"
#include "vmserv/control/view_geometry.hpp"
#include "vmserv/geometry/collineation.hpp"

#include <cstdint>
#include <optional>
#include <unordered_map>
#include <vector>

namespace vmserv {

/** \brief The parameters of the estimation of the current collineations. */
struct HomographyGeometryParams {
  int nH = 25;                    ///< N_h: tracked points of an image for a direct collineation
  int minTracked = 8;             ///< inliers the fallback needs
  double ransacThresholdPx = 2.0; ///< inlier threshold [px]
  std::uint32_t seed = 1;         ///< seed of the RANSAC samplers
};

/** \brief The current collineations and their decompositions (with continuity along the motion). */
class HomographyViewGeometry final : public ViewGeometry {
public:
  HomographyViewGeometry(const ImagePathData &path, const HomographyGeometryParams &params);

  void reset() override;
  void initializeAtStart() override;
  GeometryUpdate update(const TrackSet &tracks, int first, int last) override;
  std::unique_ptr<State> save() const override;
  void restore(const State &saved) override;
  bool known(int i) const override { return m_tG.at(i).has_value(); }
  bool isDirect(int i) const override { return m_direct.at(i); }
  bool predict(int i, int row, Eigen::Vector2d &pixel) const override;
  std::optional<Eigen::Matrix3d> localWarp(int i, int /*row*/) const override { return m_tG.at(i); }
  std::optional<ViewToImage> viewTo(int i, std::string &why) override;
  void prepareView(int i) override;
  Eigen::VectorXd depthRatios(int i, const std::vector<long> &ids, const Points2 &metric) override;

  /** \brief tG_i (pixels) of the last frame, if known. */
  std::optional<Eigen::Matrix3d> collineation(int i) const override { return m_tG.at(i); }
  /** \brief The decomposition of tG_i found by viewTo(i) this frame, if any. */
  const std::optional<PlanarMotion> &motion(int i) const { return m_motion.at(i); }

private:
  /** The decomposition of tG_i with continuity: the previous solution for image i, else the
   *  fronto-parallel normal. */
  std::optional<PlanarMotion> decompose(int i, std::string &why);
  /** The decomposition decompose() stores, computed and returned only. */
  std::optional<PlanarMotion> solveMotion(int i, std::string &why) const;
  /** The direct estimate of tG_i from image i's tracked points (at least N_h); flags the outliers. */
  bool estimateDirect(int i, const TrackSet &tracks, Eigen::Matrix3d &G, std::vector<char> &outlier);
  /** The direct estimate for the image with the most tracks, from every track transferred into it. */
  int fallback(const TrackSet &tracks, std::vector<std::optional<Eigen::Matrix3d>> &tG,
               std::vector<char> &direct, std::vector<char> &outlier);
  /** \p G normalized (det > 0, middle singular value 1), or empty when it is degenerate: not
   *  finite, or singular in pixels or in the metric form K^-1 G K the decomposition reads. */
  std::optional<Eigen::Matrix3d> usableCollineation(const Eigen::Matrix3d &G) const;
  /** iG_k of the path, cached. */
  const Eigen::Matrix3d &between(int i, int k);

  const ImagePathData &m_path;
  HomographyGeometryParams m_params;
  std::vector<std::optional<Eigen::Matrix3d>> m_tG; // current pixel homographies tG_i
  std::vector<char> m_direct;
  std::vector<std::optional<PlanarMotion>> m_motion; // last decomposition of each image
  std::vector<char> m_viewed;                        // decomposed this frame
  struct PreparedView {                              // a decomposition computed ahead
    int image = -1;
    std::optional<PlanarMotion> motion;
    std::string why;
  };
  std::optional<PreparedView> m_prepared; // by prepareView(), for this frame's collineations
  std::vector<int> m_rows, m_members;     // work space of the direct estimates
  std::unordered_map<long long, Eigen::Matrix3d> m_between; // cache of iG_k, key i * (N + 1) + k
};

} // namespace vmserv
