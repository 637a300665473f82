#pragma once
/** \file homography.hpp
 *  \brief Robust estimation of the pixel homography (collineation) aGb with p_a ~ aGb p_b.
 */
#include "vmserv/types.hpp"

#include <cstdint>
#include <vector>

namespace vmserv {

/** \brief Settings of the seeded RANSAC homography estimator. */
struct RansacOptions {
  double thresholdPx = 2.0;  ///< transfer error (pixels, in image a) under which a match is an inlier
  int maxIterations = 2000;  ///< upper bound on RANSAC samples
  double confidence = 0.999; ///< stop when a sample free of outliers is this likely to have been drawn
  int minInliers = 4;        ///< fewer inliers than this is "no consensus"
  std::uint32_t seed = 0;    ///< the sampler's seed: the same input and seed give the same result
};

/** \brief Result of a robust fit. Every inlier's transfer error is at most the threshold. */
struct HomographyFit {
  Eigen::Matrix3d aGb = Eigen::Matrix3d::Identity(); ///< pixel homography, p_a ~ aGb p_b, ||aGb||_F = 1
  std::vector<bool> inliers;                         ///< one flag a correspondence
  int numInliers = 0;
  double rmsErrorPx = 0.0; ///< RMS transfer error of the inliers
  double maxErrorPx = 0.0; ///< largest transfer error of the inliers (<= thresholdPx)
  int iterations = 0;      ///< RANSAC samples drawn
};

/** \brief The largest |coordinate| of a correspondence (pixel or metric): beyond it the DLT's
 *  normalization squares past the range of a double. */
constexpr double kMaxPointCoordinate = 1e12;

/** \brief Throws InvalidInput unless \p pb and \p pa are finite, within kMaxPointCoordinate, of
 *  equal length >= \p minCount, with at least 4 distinct points on each side, not all on one
 *  line. */
void checkCorrespondences(const Points2 &pb, const Points2 &pa, int minCount = 4);

/** \brief Least-squares homography through all correspondences (ViSP's normalized DLT). */
Eigen::Matrix3d homographyDLT(const Points2 &pb, const Points2 &pa);

/** \brief Transfer error |p_a - aGb p_b| in pixels, one value a row (infinite for points mapped to
 *  infinity or beyond the range of a double, never NaN). Throws InvalidInput if \p pb and \p pa
 *  differ in length. */
Eigen::VectorXd transferErrors(const Eigen::Matrix3d &aGb, const Points2 &pb, const Points2 &pa);

/** \brief Robust homography: seeded RANSAC on minimal samples (the DLT of four points), refit on the
 *  consensus (ViSP's normalized DLT) until the inlier set is stable, then a post-check that every
 *  inlier lies within the threshold.
 *  Throws InvalidInput on bad input or when fewer than minInliers correspondences agree. */
HomographyFit estimateHomography(const Points2 &pb, const Points2 &pa, const RansacOptions &options = {});

} // namespace vmserv
