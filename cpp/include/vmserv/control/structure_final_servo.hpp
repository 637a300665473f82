#pragma once
/** \file structure_final_servo.hpp
 *  \brief The final stage on a path with local 3D structure: 2.5D visual servoing (Malis,
 *  Chaumette and Boudet, 1999) to the desired image. Its features: the image point of a
 *  reference 3D point (the centroid of the desired image's reconstructed points), the log of its
 *  depth ratio log(Z / Z*), and theta u of the rotation cdRc (ViSP's vpFeaturePoint,
 *  vpFeatureDepth and vpFeatureThetaU in a vpServo task): the reference point goes straight to its
 *  place in the image, the rotation decreases exponentially, decoupled from it.
 *
 *  Scale: the structure is known up to the path's global scale. Everything the servo reads is
 *  scale-free (X = [t / d_N, theta u] and the centroid over d_N); it assumes the desired view is
 *  plane_distance from its scene (d_N = plane_distance), so the depths in its interaction matrix,
 *  and with them the translational gain, are off by the ratio of that assumption to the truth.
 *  2.5D servoing stays stable under such a depth error; the convergence test's translation
 *  (|t / d_N| plane_distance) is in the same assumed metres.
 */
#include "vmserv/types.hpp"

namespace vmserv {

/** \brief The parameters of the 2.5D final servo. */
struct StructureFinalServoParams {
  double gain = 1.0;          ///< lambda [1/s]
  double planeDistance = 0.8; ///< the assumed distance d_N of the desired view to its scene [m]
};

/** \brief The 2.5D visual servo from the pose to the desired image and a reference point. */
class StructureFinalServo {
public:
  explicit StructureFinalServo(const StructureFinalServoParams &params = {})
      : m_params(params) {}

  /** \brief The camera twist [v, w] (m/s, rad/s) toward the desired view.
   *  \param X [-c t_d / d_N, -theta u(cRd)]: the current camera to the desired one.
   *  \param centroid the reference point in the desired camera's frame over d_N (its z > 0).
   *  Throws InvalidInput when the reference point is not in front of either camera. */
  Vector6 twist(const Vector6 &X, const Eigen::Vector3d &centroid) const;

private:
  StructureFinalServoParams m_params;
};

} // namespace vmserv
