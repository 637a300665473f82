#pragma once
/** \file feature_tracker.hpp
 *  \brief KLT point tracking (ViSP's vpKltOpencv) from a reference frame to the current one, with a
 *  photometric check: a track whose patch no longer looks like its reference patch (zero-mean
 *  normalized cross-correlation below a threshold, e.g. occluded or on a blank frame) is dropped.
 */
#include <opencv2/core.hpp>

#include <functional>
#include <memory>
#include <mutex>
#include <vector>

class vpKltOpencv;

namespace vmserv {

/** \brief Settings of the tracker. */
struct TrackerParams {
  int window = 15;       ///< KLT window [px]
  int levels = 3;        ///< pyramid levels
  double minEig = 1e-4;  ///< KLT minimum eigenvalue threshold
  int maxFeatures = 400; ///< capacity
  int patch = 11;        ///< side of the patch of the photometric check [px]
  double minNcc = 0.7;   ///< tracks with a lower zero-mean NCC are dropped
};

/** \brief Tracks a set of identified points from a reference image into a new image.
 *
 *  Thread-safe: concurrent calls of track() on one tracker are serialized by an internal mutex
 *  (the underlying KLT tracker keeps state between its initialization and its tracking). */
class FeatureTracker {
public:
  explicit FeatureTracker(const TrackerParams &params = {});
  ~FeatureTracker();

  /** \brief Work on the KLT's tracks (ids, positions in the current image) that runs while the
   *  photometric check does: the tracks before the check, in the order of the survivors (which are
   *  among them). */
  using Alongside = std::function<void(const std::vector<long> &ids, const std::vector<cv::Point2f> &points)>;

  /** \brief Track \p points (with \p ids) of \p reference into \p current. Lost, out-of-image and
   *  photometrically inconsistent tracks are dropped: the survivors are in outIds/outPoints.
   *  \p alongside, when given, runs once on the tracks before the photometric check (not at all
   *  without points), on another core while the check runs when one is free (the check's results
   *  are the same either way).
   *  Throws InvalidInput (naming "reference", "current", "points" or "ids") for an empty image, an
   *  image that is not 8-bit grey, images of different sizes, ids and points of different lengths,
   *  or a non-finite point. */
  void track(const cv::Mat &reference, const std::vector<cv::Point2f> &points, const std::vector<long> &ids,
             const cv::Mat &current, std::vector<long> &outIds, std::vector<cv::Point2f> &outPoints,
             const Alongside &alongside = {});

private:
  TrackerParams m_params;
  std::unique_ptr<vpKltOpencv> m_klt;
  std::mutex m_mutex;                               // guards m_klt and the buffers below
  std::vector<long> m_candidateIds;                 // the KLT's tracks before the photometric check,
  std::vector<cv::Point2f> m_candidates, m_sources; // their positions in the current and reference images
};

/** \brief Zero-mean normalized cross-correlation of the \p side x \p side patches of \p a at \p pa
 *  and \p b at \p pb (bilinear); -1 for a flat patch. */
double patchNcc(const cv::Mat &a, cv::Point2f pa, const cv::Mat &b, cv::Point2f pb, int side);

} // namespace vmserv
