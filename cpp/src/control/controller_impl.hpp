#pragma once
// Private to the controller's sources: its state and the helpers the laws share.
#include "vmserv/control/controller.hpp"
#include "vmserv/control/feature_tracker.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <unordered_map>
#include <vector>

#include <opencv2/core.hpp>

namespace vmserv {
namespace detail {

/** p ~ G (u, v, 1); ok is false when the point maps to or behind infinity. */
Eigen::Vector3d transferPixel(const Eigen::Matrix3d &G, double u, double v, bool &ok);
/** SVD pseudo-inverse; cond receives the condition number. */
Eigen::MatrixXd pseudoInverse(const Eigen::MatrixXd &A, double &cond);
/** Guided matching of path point m (image pathGrey, homography tGi) near p in frame. */
bool refinePrediction(const cv::Mat &pathGrey, const Eigen::Matrix3d &tGi, const Eigen::Vector2d &m,
                      cv::Point2f &p, const cv::Mat &frame, int radius, double minScore);

/** A result that stops the camera: zero twist, the status and the reason. */
StepResult stopped(StepResult res, ControllerStatus status, const std::string &why, int numTracked);
/** Saturates the law's twist and applies the stall and finiteness checks. */
StepResult finished(StepResult res, ControllerStatus status, const ControllerParams &p, bool stalled,
                    int numTracked);

} // namespace detail

struct Controller::Impl {
  FeatureTracker tracker;
  bool initialized = false;
  bool stalled = false;
  bool converged = false;
  bool finalStage = false;
  int step = 0;
  cv::Mat lastImage;     // the last good frame
  std::vector<long> ids; // tracks in lastImage
  std::vector<cv::Point2f> pts;
  std::vector<int> sources;                       // path image each track was reprojected from
  std::vector<std::optional<Eigen::Matrix3d>> tG; // current pixel homographies tG_i
  std::vector<bool> direct;
  std::vector<std::optional<PlanarMotion>> lastMotion; // decompositions, for continuity
  int reached = 0; // default mode: highest matching set considered reached
  int focus = 0;   // the image the law works toward (attracted set's, or the target): reprojection
                   // favours it
  int behind = 0;  // points whose last path image is before this one are no longer needed
  // progress bookkeeping
  int bestKey = -1;
  double bestMetric = std::numeric_limits<double>::infinity();
  int sinceProgress = 0;
  int sinceDecrease = 0;
  double bestPotential = std::numeric_limits<double>::infinity();
  int potentialOf = -1;
  Vector6 filteredX = Vector6::Zero();
  bool haveFiltered = false;
  int belowThreshold = 0;
  std::unordered_map<long, cv::Point2f> visible; // tracked points inside C_free, by id
  // comparison methods (IBVS): the target image, and the interpolation of method (a)
  int target = 1;
  bool reachingTarget = false;              // (a): converging to the target after the interpolation
  int interpStart = 0;                      // step at which the interpolation toward the target began
  int interpSteps = 1;                      // its duration in steps
  std::optional<PlanarMotion> interpMotion; // (target-1)M_target from the path's collineation
  int targetHeld = 0;                       // (a): consecutive steps within the intermediate tolerance

  static constexpr double kSmallTranslation = 0.05; ///< |t/d| under which the normal is kept

  /** The decomposition of tG_i (pixels) with continuity: the previous solution for image i, else
   *  the fronto-parallel normal. Empty, with the reason in \p why, when it fails. */
  std::optional<PlanarMotion> decompose(int i, const Eigen::Matrix3d &G, const CameraIntrinsics &cam,
                                        std::string &why) {
    const Eigen::Matrix3d H = normalizeCollineation(cam.Kinv() * G * cam.K());
    DecompositionPrior prior;
    if (lastMotion[i])
      prior.previous = lastMotion[i];
    else
      prior.normal = Eigen::Vector3d(0.0, 0.0, 1.0);
    try {
      PlanarMotion m;
      try {
        m = decomposeCollineation(H, prior);
      } catch (const InvalidInput &) {
        // near the view (H close to a rotation) no general solution may pass the visibility
        // test; the normal found earlier still determines the motion
        if (!lastMotion[i])
          throw;
        m = decomposeWithNormal(H, lastMotion[i]->n);
      }
      // Near the view (|t/d| small) the normal of the general decomposition is undetermined; the
      // plane's normal in frame i is a constant of the scene, so the one found earlier is kept.
      if (m.tOverD.norm() < kSmallTranslation)
        m = decomposeWithNormal(H, lastMotion[i] ? lastMotion[i]->n : Eigen::Vector3d(0.0, 0.0, 1.0));
      lastMotion[i] = m;
    } catch (const InvalidInput &e) {
      why = e.what();
      return std::nullopt;
    }
    return lastMotion[i];
  }

  /** Filters X and counts the steps below the thresholds; true once converged. */
  bool convergence(const Vector6 &X, const ControllerParams &p) {
    filteredX = haveFiltered ? Vector6((1.0 - p.convergenceFilter) * filteredX + p.convergenceFilter * X) : X;
    haveFiltered = true;
    const double tErr = filteredX.head<3>().norm() * p.planeDistance;
    const double rErr = filteredX.tail<3>().norm() * 180.0 / M_PI;
    if (tErr < p.convergedTranslation && rErr < p.convergedRotationDeg)
      converged = ++belowThreshold >= p.convergedSteps;
    else
      belowThreshold = 0;
    return converged;
  }

  /** Book-keeping of progress; sets stalled after stallSteps steps without progress. */
  void progress(int key, double metric, int stallSteps) {
    // progress: a later stage or set, or a relative decrease of the metric of at least 1e-3
    if (key > bestKey || metric < bestMetric - 1e-3 * std::abs(bestMetric) - 1e-12) {
      if (key > bestKey)
        bestMetric = std::numeric_limits<double>::infinity();
      bestKey = std::max(bestKey, key);
      bestMetric = std::min(bestMetric, metric);
      sinceProgress = 0;
    } else if (++sinceProgress > stallSteps) {
      stalled = true;
    }
  }

  std::mt19937 noise; // fault injection of tracking noise

  explicit Impl(const TrackerParams &tp)
      : tracker(tp) {}
};

} // namespace vmserv
