#pragma once
/** \file progress_monitor.hpp
 *  \brief The stall detection shared by the laws: progress is a later stage (a larger key) or a
 *  relative decrease of the stage's metric; none for too many steps stops the camera.
 */
#include <algorithm>
#include <cmath>
#include <limits>

namespace vmserv {

/** \brief Book-keeping of progress along the motion. */
struct ProgressMonitor {
  int bestKey = -1;
  double bestMetric = std::numeric_limits<double>::infinity();
  int sinceProgress = 0;
  bool stalled = false; ///< set once stallSteps steps passed without progress (terminal until reset)

  /** \brief Records a step at stage \p key with metric \p metric (lower is better). */
  void record(int key, double metric, int stallSteps) {
    // progress: a later stage, or a relative decrease of the metric of at least 1e-3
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
  /** \brief A step that advances by itself (e.g. with time): not a stall. */
  void advancing() { sinceProgress = 0; }
};

} // namespace vmserv
