#pragma once
/** \file controller.hpp
 *  \brief The online controller of Section III.B: every camera frame, KLT tracking, current
 *  collineations (direct or composed), reprojection of the not-yet-visible points, the choice of
 *  the attracted matching set, the visibility potential and the control law; then the hybrid servo
 *  on X = [t/d, theta u] until convergence.
 */
#include "vmserv/control/image_path.hpp"
#include "vmserv/control/potential.hpp"
#include "vmserv/geometry/collineation.hpp"

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace vmserv {

/** \brief Which law: the paper's as written, or the default with the additions that make it converge. */
enum class ControlMode {
  Paper,  ///< attracts M_{i*}, full 6-DOF pseudo-inverse, no stall breaker
  Default ///< attracts M_{i*+1}; the potential drives (vx, vy) (and wz with potentialYaw, else wz = 0
          ///< until the final stage); (vz, wx, wy) hold the plane view
};

/** \brief The control method: the proposed law, or one of the comparison methods of Section IV,
 *  all on the same perception (tracking, collineations, reprojection). */
enum class Method {
  Proposed,      ///< the visibility potential (Section III.B), in the mode of ControllerParams::mode
  Interpolation, ///< (a) the displacement of each consecutive pair, interpolated into desired
                 ///< feature trajectories followed by IBVS, converging to every image
  Switching      ///< (b) IBVS to the next image, switched once N_h of its points are visible
};

/** \brief What a step did, or why it stopped the camera. */
enum class ControllerStatus {
  Running,            ///< visibility-potential stage
  FinalApproach,      ///< hybrid servo on X toward the desired image
  Converged,          ///< at the desired pose (filtered X below the thresholds): zero twist
  FeaturesLost,       ///< too few tracked points: zero twist until they are found again
  CollineationFailed, ///< no current collineation could be estimated: zero twist
  NonPositiveDepth,   ///< a depth ratio was not positive: zero twist
  Stalled,            ///< no progress for too many steps: zero twist (terminal until reset)
  NumericalFailure,   ///< the law gave a non-finite twist: zero twist
  InvalidInput        ///< the image was unusable (size, emptiness): zero twist
};

/** \brief The status's name in UPPER_SNAKE_CASE, as printed and logged. */
const char *statusName(ControllerStatus s);

/** \brief Controller parameters (units in brackets). */
struct ControllerParams {
  Method method = Method::Proposed;
  ControlMode mode = ControlMode::Default;
  double eps = 2e-3;                    ///< gain of the potential stage [m/s per unit gradient]
  double k = 1.0;                       ///< potential sharpness [1/px]
  double t = 0.5;                       ///< potential offset (no effect on the gradient)
  int nM = 6;                           ///< N_M: visible points of a matching set for it to count in i*
  int nH = 25;                          ///< N_h: tracked points of an image for a direct collineation
  double freeMarginPx = 20.0;           ///< C_free = the image shrunk by this margin [px]
  double planeDistance = 0.8;           ///< the assumed distance d from the path views to the plane [m]
  double maxLinearSpeed = 0.1;          ///< [m/s]
  double maxAngularSpeed = 0.4;         ///< [rad/s]
  double holdGain = 1.0;                ///< default mode: gain holding (vz, wx, wy) [1/s]
  bool potentialYaw = false;            ///< default mode: the potential also drives wz (else wz = 0
                                        ///< until the final stage; see docs/method.md)
  double finalGain = 1.0;               ///< gain of the final hybrid servo [1/s]
  int finalMinPoints = 25;              ///< tracked points of the desired image to start the final stage
  double convergedTranslation = 1e-3;   ///< |t/d| * planeDistance under which it is at the goal [m]
  double convergedRotationDeg = 0.1;    ///< theta under which it is at the goal [deg]
  int convergedSteps = 10;              ///< consecutive steps below both thresholds
  double convergenceFilter = 0.3;       ///< exponential filter weight of a new X in the test
  int minTracked = 8;                   ///< fewer tracked points: FEATURES_LOST
  int stallSteps = 150;                 ///< steps without progress before STALLED
  double ransacThresholdPx = 2.0;       ///< inlier threshold of the current collineations [px]
  std::uint32_t seed = 1;               ///< seed of every random estimator
  int maxTracked = 400;                 ///< tracker capacity
  int kltWindow = 15;                   ///< KLT window [px]
  int kltLevels = 3;                    ///< KLT pyramid levels
  double kltMinEig = 1e-4;              ///< KLT minimum eigenvalue threshold
  double minNcc = 0.7;                  ///< photometric check of the tracks (zero-mean NCC)
  int refineRadius = 8;                 ///< search radius of the guided refinement of reprojected
                                        ///< points [px]; 0 disables it
  double refineMinScore = 0.8;          ///< a reprojected point is added only if its path-image patch,
                                        ///< warped by tG_i, matches this well (NCC)
  double trackingNoisePx = 0.0;         ///< fault injection: Gaussian noise added to every KLT
                                        ///< measurement (seeded) [px]; 0 in normal use
  double dt = 0.04;                     ///< control period, for the timing of method (a) [s]
  double intermediateTolerancePx = 1.0; ///< (a): mean feature error at which an intermediate image
                                        ///< is reached [px]
  int breakSteps = 40;                  ///< default mode: steps without potential decrease before the
                                        ///< attracted set moves on (stall breaker)

  /** \brief Throws InvalidInput naming the first bad parameter. */
  void validate() const;
};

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
  int numRemoved = 0;               ///< tracks removed (numLost + numOutliers + numLeft)
  int numLost = 0;                  ///< tracks lost by KLT or failing the photometric check
  int numOutliers = 0;              ///< tracks disagreeing with the current collineations
  int numLeft = 0;                  ///< tracks that left C_free, or that no upcoming image holds
  int numRejected = 0;              ///< reprojected points not added: their patch was not found
  int numDirect = 0;                ///< path images with a direct collineation
  double potential = 0.0;           ///< V of the attracted set
  double errorNorm = 0.0;           ///< ||X|| in the final stage
  double conditionNumber = 0.0;     ///< cond(L) of the law's matrix
  double saturation = 1.0;          ///< the scale applied to the twist (1: not saturated)
  std::vector<int> visiblePerImage; ///< card(V_i) for every path image
};

class FeatureTracker;

/** \brief The controller. Feed it every camera frame with step(); apply the returned twist. */
class Controller {
public:
  Controller(ImagePathData path, ControllerParams params);
  ~Controller();
  Controller(const Controller &) = delete;
  Controller &operator=(const Controller &) = delete;

  /** \brief One control iteration on the current grey image (row-major, width x height of the
   *  path's camera). The first frame is taken as the initial image psi_0. */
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
  /** \brief tG_i (pixels) of the last step, if known. */
  std::optional<Eigen::Matrix3d> currentHomography(int i) const;
  /** \brief The free area. */
  const VisibilityPotential &freeArea() const { return m_potential; }

private:
  struct Impl;
  ImagePathData m_path;
  ControllerParams m_params;
  VisibilityPotential m_potential;
  std::unique_ptr<Impl> m_impl;
};

/** \brief Scale the whole twist so that |v| <= maxLinear and |w| <= maxAngular, direction kept;
 *  returns the scale used (1 if within limits). A non-finite twist becomes zero (returns 0). */
double saturateTwist(Vector6 &twist, double maxLinear, double maxAngular);

} // namespace vmserv
