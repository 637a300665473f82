#pragma once
/** \file collineation.hpp
 *  \brief Metric collineations of a planar scene (Section III.A): aHb = aRb + (atb / d_b) n_b^T,
 *  m_a ~ aHb m_b. Composition along a path (eq. 2), transfer of points, decomposition into
 *  (R, t/d, n) with a stable choice of solution, the depth ratio rho (eq. 1), the partial pose X.
 */
#include "vmserv/types.hpp"

#include <optional>
#include <vector>

namespace vmserv {

/** \brief H = K^-1 G K: the metric collineation of a pixel homography G. */
Eigen::Matrix3d metricFromPixel(const Eigen::Matrix3d &G, const CameraIntrinsics &cam);
/** \brief G = K H K^-1: the pixel homography of a metric collineation H. */
Eigen::Matrix3d pixelFromMetric(const Eigen::Matrix3d &H, const CameraIntrinsics &cam);

/** \brief The collineation scaled so that its middle singular value is 1 and its determinant is
 *  positive: the scale at which H = R + t n^T / d holds exactly. Throws on a singular or
 *  non-finite matrix. */
Eigen::Matrix3d normalizeCollineation(const Eigen::Matrix3d &H);

/** \brief iH_k = iH_{i+1} * ... * {k-1}H_k (eq. 2): the product of the chain in order, normalized. */
Eigen::Matrix3d composeChain(const std::vector<Eigen::Matrix3d> &chain);

/** \brief m_a ~ aHb m_b for every row of \p pointsB (metric or pixel, as the matrix is). Throws
 *  InvalidInput for non-finite input or a point mapped to (or behind) infinity. */
Points2 transferPoints(const Eigen::Matrix3d &aHb, const Points2 &pointsB);

/** \brief One solution of the decomposition aHb = aRb + (atb/d_b) n_b^T. */
struct PlanarMotion {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();    ///< aRb
  Eigen::Vector3d tOverD = Eigen::Vector3d::Zero();   ///< atb / d_b
  Eigen::Vector3d n = Eigen::Vector3d(0.0, 0.0, 1.0); ///< unit normal of the plane in frame b
};

/** \brief aRb + (atb/d_b) n_b^T, e.g. to build the collineation of a known scene. */
Eigen::Matrix3d collineationFromMotion(const PlanarMotion &m);

/** \brief What decides among the decomposition's solutions. */
struct DecompositionPrior {
  /** Expected plane normal in frame b: the solution whose normal is closest wins. */
  std::optional<Eigen::Vector3d> normal;
  /** The previous solution (continuity along a motion): the nearest in rotation and normal wins.
   *  Used when no normal is given. */
  std::optional<PlanarMotion> previous;
  /** Metric points of image b that must lie in front of both cameras (empty: the image centre). */
  Points2 pointsB;
};

/** \brief All solutions of ViSP's decomposition of \p aHb that reproduce it and put the reference
 *  points (metric, image b; empty: the image centre) in front of both cameras: at most 2 for a
 *  general motion. \p hintNormals are extra guides for ViSP's normal-guided variant. */
std::vector<PlanarMotion> decomposeCollineationAll(const Eigen::Matrix3d &aHb,
                                                   const Points2 &pointsB = Points2(),
                                                   const std::vector<Eigen::Vector3d> &hintNormals = {});

/** \brief The decomposition chosen by the prior (normal, else previous solution, else ViSP's
 *  default normal (0, 0, 1)). Throws InvalidInput when no solution is physically valid. */
PlanarMotion decomposeCollineation(const Eigen::Matrix3d &aHb, const DecompositionPrior &prior = {});

/** \brief The decomposition of \p aHb for a known plane normal \p nB (frame b): R maps the plane's
 *  directions as H does (closest rotation), t/d = H n - R n. Well-posed even when t/d is tiny, where
 *  the normal of the general decomposition is undetermined. */
PlanarMotion decomposeWithNormal(const Eigen::Matrix3d &aHb, const Eigen::Vector3d &nB);

/** \brief Depth ratios rho_j = Z_{a,j} / d_b of eq. (1) for metric points of image a:
 *  rho = (1 + n_b^T aRb^T (atb/d_b)) / (n_b^T aRb^T m_a). Throws InvalidInput if a depth is not
 *  positive (the point is not on the plane in front of camera a). */
Eigen::VectorXd depthRatios(const PlanarMotion &aMb, const Points2 &metricA);

/** \brief The partial pose error X = [-(atb/d_b), -theta u(aRb)] of frame a (current) with respect
 *  to frame b (desired): zero at the goal; the hybrid law T = -eps X drives the camera along the
 *  straight line to the goal (see docs/method.md). */
Vector6 partialPose(const PlanarMotion &aMb);

/** \brief theta u of a rotation matrix (ViSP's vpThetaUVector). */
Eigen::Vector3d thetaU(const Eigen::Matrix3d &R);

} // namespace vmserv
