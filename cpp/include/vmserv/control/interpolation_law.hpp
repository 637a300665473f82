#pragma once
/** \file interpolation_law.hpp
 *  \brief Comparison method (a) of Section IV: the planned displacement of each consecutive pair
 *  (from the path's collineation), interpolated into desired feature trajectories (rotation along
 *  the geodesic, translation linearly) followed by IBVS with feed-forward, converging to every
 *  image of the path.
 */
#include "vmserv/control/image_based_servo.hpp"
#include "vmserv/control/method_law.hpp"
#include "vmserv/geometry/collineation.hpp"

#include <optional>

namespace vmserv {

/** \brief Pixel positions of the points \p pixK of psi_k seen from the pose at fraction \p tau of
 *  the displacement (k-1)M_k = (R, t/d, n): tauH_k = R_tau^T R + (1 - tau) R_tau^T (t/d) n^T. */
Points2 interpolatedFeatures(const PlanarMotion &m, double tau, const Points2 &pixK,
                             const CameraIntrinsics &cam);

/** \brief The interpolation law; one step() a frame. */
class InterpolationLaw final : public MethodLaw {
public:
  InterpolationLaw(const ImagePathData &path, const ControllerParams &params);
  /** \brief The step on the perception in \p ctx; res carries the step's figures so far. */
  StepResult step(LawContext &ctx, StepResult res) override;
  /** \brief The image servoed on. */
  int target() const { return m_target; }

private:
  ImageBasedServo m_servo;
  int m_target = 1;
  bool m_reachingTarget = false;        // converging to the target after the interpolation
  int m_start = 0;                      // step at which the interpolation toward it began
  int m_steps = 1;                      // its duration in steps
  std::optional<PlanarMotion> m_motion; // (target-1)M_target from the path's collineation
  TargetHold m_hold;
};

} // namespace vmserv
