#pragma once
/** \file visibility.hpp
 *  \brief Visibility and reprojection (Section III.B): tracks leaving C_free are removed (with a
 *  hysteresis), the points of the path images predicted inside C_free are added after a guided
 *  refinement, within the tracker's capacity; then V_i, the tracked points of each path image
 *  inside C_free, is counted.
 */
#include "vmserv/control/image_path.hpp"
#include "vmserv/control/potential.hpp"
#include "vmserv/control/track_set.hpp"
#include "vmserv/control/view_geometry.hpp"

#include <opencv2/core.hpp>

#include <unordered_map>
#include <vector>

namespace vmserv {

/** \brief The parameters of the visibility stage. */
struct VisibilityParams {
  double freeMarginPx = 20.0;  ///< C_free's margin; tracks are removed half of it outside C_free [px]
  int maxTracked = 400;        ///< tracker capacity
  int refineRadius = 8;        ///< search radius of the guided refinement [px]; 0 disables it
  double refineMinScore = 0.8; ///< NCC a reprojected point needs to be added
};

/** \brief The tracked points inside C_free: their positions by id, and card(V_i) per path image. */
struct VisibleSet {
  std::unordered_map<long, cv::Point2f> positionOf; ///< pixels in the current frame
  std::vector<int> perImage;                        ///< card(V_i), one entry a path image

  /** \brief Whether point \p id is visible; its position into \p at if so. */
  bool find(long id, cv::Point2f &at) const {
    const auto it = positionOf.find(id);
    if (it == positionOf.end())
      return false;
    at = it->second;
    return true;
  }
  /** \brief How many of \p ids are visible. */
  int count(const std::vector<long> &ids) const;
};

/** \brief What the update did to the tracks. */
struct VisibilityChanges {
  int left = 0;     ///< tracks removed: outside C_free, or (tracker nearly full) needed no more
  int added = 0;    ///< reprojected points added
  int rejected = 0; ///< reprojected points whose patch was not found
};

/** \brief What a re-measurement searched and did not find, by track id (sorted). */
struct Remeasured {
  std::vector<long> searched, failed;
};

/** \brief The visibility stage of one frame. */
class Visibility {
public:
  Visibility(const ImagePathData &path, const VisibilityPotential &freeArea, const VisibilityParams &params);

  /** \brief Re-measures the tracks of path image \p image against the image itself (guided
   *  matching from their tracked position, radius 3 px), so that tracking drift does not bias them;
   *  returns the ids searched and those not found (each sorted). */
  Remeasured remeasure(int image, TrackSet &tracks, const ViewGeometry &geometry, const cv::Mat &frame) const;
  /** \brief Of the tracks (\p ids, \p points and, when given, \p sources, in step), those
   *  \p r did not find are removed when they are a tenth or more of those it searched among these
   *  tracks: something covers the view (an occluder, whose edge the KLT may follow); fewer
   *  misses are a patch's change of viewpoint, kept. Returns how many were removed. */
  static int dropHidden(std::vector<long> &ids, std::vector<cv::Point2f> &points, std::vector<int> *sources,
                        const Remeasured &r);
  /** \brief Removes the tracks outside C_free (hysteresis: half the margin) and, when the tracker is
   *  over 3/4 full, those of points no path image from \p behind on holds. */
  int removeLeaving(TrackSet &tracks, int behind) const;
  /** \brief Adds the points of the path images predicted inside C_free and found by guided
   *  matching; upcoming images (>= \p focus) first, direct before composed, nearest first. Points
   *  no image from \p behind on holds are not added. */
  void addEntering(TrackSet &tracks, const ViewGeometry &geometry, const cv::Mat &frame, int focus,
                   int behind, VisibilityChanges &changes) const;
  /** \brief Whether (u, v) [px] lies in C_free. */
  bool inFreeArea(double u, double v) const { return m_free.contains(u, v); }
  /** \brief V_i for every path image. */
  void measure(const TrackSet &tracks, VisibleSet &visible) const;

private:
  const ImagePathData &m_path;
  VisibilityPotential m_free;
  VisibilityParams m_params;
};

} // namespace vmserv
