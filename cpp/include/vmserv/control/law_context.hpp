#pragma once
/** \file law_context.hpp
 *  \brief What every law works on in a step (the perception of the frame and the shared
 *  book-keeping), and what it tells the perception of the next frame.
 */
#include "vmserv/control/controller.hpp"
#include "vmserv/control/convergence_filter.hpp"
#include "vmserv/control/progress_monitor.hpp"
#include "vmserv/control/view_geometry.hpp"
#include "vmserv/control/visibility.hpp"

namespace vmserv {

/** \brief Where the law works along the path: the perception favours it in the next frame. */
struct PerceptionFocus {
  int focus = 0;          ///< the image the law works toward: reprojection favours it
  int behind = 0;         ///< points whose last path image is before this one are no longer needed
  bool atDesired = false; ///< servoing on the desired image: its points are re-measured against it
};

/** \brief The inputs and shared state of a law in one step. */
struct LawContext {
  const ImagePathData &path;
  const ControllerParams &params;
  ViewGeometry &geometry;
  const VisibleSet &visible;
  ProgressMonitor &progress;
  ConvergenceFilter &convergence; ///< the convergence test at the desired image, every law's
  PerceptionFocus &focus;
  int numTracked; ///< tracks after the update, reported by stopped steps
};

} // namespace vmserv
