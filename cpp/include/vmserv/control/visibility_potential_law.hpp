#pragma once
/** \file visibility_potential_law.hpp
 *  \brief The visibility-potential law (Section III.B.5), in separate steps as in a visual servo:
 *  the features (M_a's points in the current frame: tracked inside C_free, else predicted from
 *  I_{a+1}), the potential V and its gradient, the interaction matrix with the depth ratios, and
 *  the law T = -eps L+ grad V. The default mode drives only (vx, vy) (and wz with potentialYaw)
 *  with it and holds (vz, wx, wy) on the plane view of I_{a+1}; the paper's mode drives all six.
 */
#include "vmserv/control/controller.hpp"
#include "vmserv/control/law_context.hpp"
#include "vmserv/control/potential.hpp"

#include <string>
#include <vector>

namespace vmserv {

/** \brief The parameters of the law. */
struct PotentialLawParams {
  ControlMode mode = ControlMode::Default;
  double eps = 2e-3;          ///< gain [m/s per unit gradient]
  double planeDistance = 0.8; ///< d [m]
  double holdGain = 1.0;      ///< default mode: gain holding (vz, wx, wy) [1/s]
  bool potentialYaw = false;  ///< default mode: the potential also drives wz
};

/** \brief The features of the attracted set in the current frame. */
struct AttractedFeatures {
  std::vector<long> ids; ///< the points of M_a with a position (tracked, or predicted in front)
  Points2 pixels;        ///< their positions (rows of ids) [px]
  int numVisible = 0;    ///< how many of them are tracked inside C_free
};

class PotentialDrive;

/** \brief The law. */
class VisibilityPotentialLaw {
public:
  VisibilityPotentialLaw(const VisibilityPotential &freeArea, const CameraIntrinsics &cam,
                         const PotentialLawParams &params)
      : m_free(freeArea)
      , m_cam(cam)
      , m_params(params) {}

  /** \brief The points of M_a in the current frame: tracked if visible, else predicted from path
   *  image \p reference (a + 1); points predicted behind the camera are left out. */
  AttractedFeatures features(const std::vector<long> &Ma, int reference, const ImagePathData &path,
                             const VisibleSet &visible, const ViewGeometry &geometry) const;
  /** \brief V of the points and its gradient with respect to their metric coordinates (2n, x then
   *  y of each point). */
  double potential(const Points2 &pixels, Eigen::VectorXd &gradient) const;
  /** \brief The twist from the interaction matrix \p L (2n x 6), the gradient and the view to the
   *  reference image (the held DOF); \p cond receives the condition number of the inverted matrix. */
  Vector6 twist(const Eigen::MatrixXd &L, const Eigen::VectorXd &gradient, const ViewToImage &view,
                double &cond) const;

  /** \brief The whole law on M_a, its descent commanded by \p drive (potential_drive.hpp): fills
   *  res (twist unsaturated, potential, condition number, attracted counts). Returns false with
   *  res stopped (zero twist, status, reason) when it cannot be computed. */
  bool compute(int a, LawContext &ctx, StepResult &res, const PotentialDrive &drive) const;
  const PotentialLawParams &params() const { return m_params; }

private:
  VisibilityPotential m_free;
  CameraIntrinsics m_cam;
  PotentialLawParams m_params;
};

} // namespace vmserv
