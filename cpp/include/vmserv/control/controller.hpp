#pragma once
/** \file controller.hpp
 *  \brief The online controller of Section III.B: every camera frame, KLT tracking, current
 *  collineations (direct or composed), reprojection of the not-yet-visible points, the choice of
 *  the attracted matching set, the visibility potential and the control law; then the hybrid servo
 *  on X = [t/d, theta u] until convergence.
 */
#include "vmserv/control/controller_params.hpp"
#include "vmserv/control/image_path.hpp"
#include "vmserv/control/potential.hpp"
#include "vmserv/control/robot_jacobian.hpp"
#include "vmserv/geometry/collineation.hpp"

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace vmserv {

/** \brief A tracked point: its global id, its pixel position, the path image it came from. */
struct TrackedPoint {
  long id;
  double u, v;
  int source;
};

/** \brief The figures of one step. */
struct StepResult {
  Vector6 twist = Vector6::Zero(); ///< camera twist [vx vy vz wx wy wz] (m/s, rad/s)
  ControllerStatus status = ControllerStatus::Running;
  std::string message;              ///< why the camera was stopped, when it was
  int step = 0;                     ///< index of this step
  int iStar = -1;                   ///< i* of the selection rule (-1 before the first selection)
  int attracted = -1;               ///< index a of the attracted matching set M_a
  int numTracked = 0;               ///< tracked points after the update
  int numAttracted = 0;             ///< points of M_a
  int numAttractedVisible = 0;      ///< points of M_a tracked inside C_free
  int numAdded = 0;                 ///< reprojected points added to the tracker
  int numRemoved = 0;               ///< tracks removed (numLost + numGeometryOutliers + numLeft)
  int numLost = 0;                  ///< tracks lost by KLT or failing the photometric check
  int numGeometryOutliers = 0;      ///< tracks disagreeing with the view geometry (collineations or pose)
  int numLeft = 0;                  ///< tracks that left C_free, or that no upcoming image holds
  int numRejected = 0;              ///< reprojected points not added: their patch was not found
  int numDirectImages = 0;          ///< path images whose geometry was estimated from their own tracks
  double potential = 0.0;           ///< V of the attracted set
  double errorNorm = 0.0;           ///< ||X|| in the final stage
  double conditionNumber = 0.0;     ///< cond(L) of the law's matrix
  double saturation = 1.0;          ///< the scale applied to the twist (1: not saturated)
  std::vector<int> visiblePerImage; ///< card(V_i) for every path image
  /// with a robot Jacobian J: the robot's velocities qdot (k), twist = J qdot; empty without one
  Eigen::VectorXd robotVelocity;
};

class FeatureTracker;

/** \brief The controller. Feed it every camera frame with step(); apply the returned twist.
 *
 *  Thread-safe: step(), reset() and the queries of the last step are serialized by an internal
 *  mutex, so that calls from several threads never see a half-updated state (each step runs whole,
 *  one after the other, and gets its own step index). One controller still follows one camera:
 *  frames of several cameras interleaved into one controller make no meaningful motion. */
class Controller {
public:
  Controller(ImagePathData path, ControllerParams params);
  ~Controller();
  Controller(const Controller &) = delete;
  Controller &operator=(const Controller &) = delete;

  /** \brief One control iteration on the current grey image (row-major, width x height of the
   *  path's camera), read during the call (it must not change meanwhile) and copied for the next
   *  one. The first frame is taken as the initial image psi_0. */
  StepResult step(const unsigned char *data, int width, int height, std::size_t rowStride);

  /** \brief Forget the motion: the next frame is the initial image again. */
  void reset();

  const ControllerParams &params() const { return m_params; }
  const ImagePathData &path() const { return m_path; }
  /** \brief The tracked points after the last step. */
  std::vector<TrackedPoint> trackedPoints() const;
  /** \brief Every point of path image \p i transferred into the current image (pixels) with the
   *  current collineation tG_i; empty if none is known. */
  Points2 reprojected(int i) const;
  /** \brief Whether tG_i was estimated directly (true) or composed (false) at the last step. */
  bool isDirect(int i) const;
  /** \brief tG_i (pixels) of the last step, if known; on a path with structure, the homography of
   *  image i's fronto-parallel plane at its median depth (empty for a degenerate pose). */
  std::optional<Eigen::Matrix3d> currentHomography(int i) const;
  /** \brief On a path with structure: cMi, path image i's camera in the current one (the path's
   *  scale), of the last step; empty otherwise or when unknown. */
  std::optional<Eigen::Matrix4d> currentPose(int i) const;
  /** \brief Solve the laws on the robot's k velocities qdot (twist = J qdot, J = cVe eJe, ViSP's
   *  L cVe eJe form), |qdot_i| <= qdotMax_i; see RobotJacobian. The robot's \p kind chooses the
   *  laws: a unicycle has its own final law (and, on a path with structure, its own potential
   *  stage); any other robot solves the camera laws on qdot. Without it (the default) the laws
   *  give a 6-DOF camera twist. Takes effect at the next step; throws InvalidInput for a bad
   *  Jacobian (the controller unchanged) or a method other than the proposed one. */
  void setRobotJacobian(const Eigen::Matrix<double, 6, 6> &cVe, const Eigen::MatrixXd &eJe,
                        const Eigen::VectorXd &qdotMax, RobotKind kind = RobotKind::Generic);
  /** \brief Back to 6-DOF camera twists. */
  void clearRobotJacobian();
  /** \brief The free area. */
  const VisibilityPotential &freeArea() const { return m_potential; }

private:
  struct Impl;
  ImagePathData m_path;
  ControllerParams m_params;
  VisibilityPotential m_potential;
  std::optional<RobotJacobian> m_robot;
  std::unique_ptr<Impl> m_impl;
  mutable std::mutex m_mutex; // guards m_impl: held by step(), reset() and the queries of the last step
};

/** \brief Scale the whole twist so that |v| <= maxLinear and |w| <= maxAngular, direction kept;
 *  returns the scale used (1 if within limits). A non-finite twist becomes zero (returns 0). */
double saturateTwist(Vector6 &twist, double maxLinear, double maxAngular);

} // namespace vmserv
