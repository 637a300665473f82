#pragma once
/** \file image_based_servo.hpp
 *  \brief Image-based visual servoing (IBVS) on the tracked points of one path image, the common
 *  core of the comparison laws (a) and (b) of Section IV: features s (tracked points of psi_k
 *  inside C_free) and s* (their positions in psi_k, or an interpolation toward them), the
 *  interaction matrix at s with the depth ratios of the view to psi_k, and
 *  T = -lambda L+ (s - s*) + L+ d(s*)/dt.
 */
#include "vmserv/control/law_context.hpp"

#include <vector>

namespace vmserv {

/** \brief The features of one path image k in the current frame. */
struct ServoFeatures {
  std::vector<long> ids; ///< tracked points of psi_k inside C_free
  Points2 current;       ///< their positions in the current frame [px]
  Points2 inTarget;      ///< their positions in psi_k [px]
};

/** \brief The IBVS step shared by the comparison laws. */
class ImageBasedServo {
public:
  /** \brief \p gain: lambda [1/s]; \p dt: the control period of the feed-forward [s]. */
  ImageBasedServo(const CameraIntrinsics &cam, double gain, double planeDistance, double dt)
      : m_cam(cam)
      , m_gain(gain)
      , m_planeDistance(planeDistance)
      , m_dt(dt) {}

  /** \brief The tracked points of path image \p k inside C_free. */
  static ServoFeatures features(int k, const ImagePathData &path, const VisibleSet &visible);
  /** \brief Makes path image \p k the target of the step (res.attracted, the focus of the
   *  reprojection) and collects its features into \p f. Returns false with res stopped
   *  (FEATURES_LOST) when fewer than 4 of its points are visible. */
  static bool target(int k, LawContext &ctx, StepResult &res, ServoFeatures &f);
  /** \brief The twist toward the desired features \p desired (now) and \p desiredNext (one period
   *  later), with the view to image \p k (its depth ratios); fills res.twist (unsaturated),
   *  res.conditionNumber and res.potential (the mean feature error [px]), and the view into \p view.
   *  Returns false with res stopped when the view or a depth is not available. */
  bool compute(int k, const ServoFeatures &f, const Points2 &desired, const Points2 &desiredNext,
               LawContext &ctx, StepResult &res, ViewToImage &view) const;

private:
  CameraIntrinsics m_cam;
  double m_gain, m_planeDistance, m_dt;
};

/** \brief Counts the consecutive steps with the mean feature error within a tolerance. */
struct TargetHold {
  int steps = 0;
  /** \brief True once the error stayed within \p tolerancePx for 5 steps (then counts again). */
  bool held(double meanErrorPx, double tolerancePx) {
    steps = meanErrorPx < tolerancePx ? steps + 1 : 0;
    if (steps < 5)
      return false;
    steps = 0;
    return true;
  }
};

} // namespace vmserv
