#pragma once
/** \file progress_monitor.hpp
 *  \brief The stall detection shared by the laws: progress is a later stage (a larger key) or a
 *  relative decrease of the stage's metric; none for too long (in seconds: steps of the control
 *  period dt, so that a finer period does not stall sooner) stops the camera.
 */
#include <algorithm>
#include <cmath>
#include <limits>

namespace vmserv {

/** \brief Book-keeping of progress along the motion. */
struct ProgressMonitor {
  int bestKey = -1;
  double bestMetric = std::numeric_limits<double>::infinity();
  int sinceProgress = 0;        ///< steps since the last progress
  double timeSinceProgress = 0; ///< their time [s]
  bool stalled = false;         ///< set once stallTime seconds passed without progress (terminal until reset)

  /** \brief Records a step of \p dt seconds at stage \p key with metric \p metric (lower is
   *  better). */
  void record(int key, double metric, double dt, double stallTime) {
    // progress: a later stage, or a relative decrease of the metric of at least 1e-3
    if (key > bestKey || metric < bestMetric - 1e-3 * std::abs(bestMetric) - 1e-12) {
      if (key > bestKey)
        bestMetric = std::numeric_limits<double>::infinity();
      bestKey = std::max(bestKey, key);
      bestMetric = std::min(bestMetric, metric);
      sinceProgress = 0;
      timeSinceProgress = 0.0;
    } else {
      ++sinceProgress;
      timeSinceProgress += dt;
      // (a relative margin for the sum of the steps: 150 x 0.04 s is 6 s, not 6 s and 1e-15)
      stalled = stalled || timeSinceProgress > stallTime * (1.0 + 1e-12);
    }
  }
  /** \brief A step that advances by itself (e.g. with time): not a stall. */
  void advancing() {
    sinceProgress = 0;
    timeSinceProgress = 0.0;
  }
};

} // namespace vmserv
