#pragma once
/** \file guided_matching.hpp
 *  \brief Guided matching of a path image's point in the current frame near its prediction: the
 *  path image's patch around the point, warped by the local homography to the current frame and
 *  centred on the prediction, is searched for around it (zero-mean NCC, sub-pixel peak).
 */
#include "vmserv/types.hpp"

#include <opencv2/core.hpp>

namespace vmserv {

/** \brief Refines the prediction \p p (pixels of \p frame) of point \p m (pixels of \p pathGrey)
 *  within \p radius pixels, with \p warp mapping path-image pixels into the frame near m. The warp
 *  is re-anchored so that m maps onto p: an error of the warp in translation does not bias the
 *  result. Returns false (p unchanged) if the patch is flat, off the frame, or matches worse than
 *  \p minScore. */
bool refineByGuidedMatching(const cv::Mat &pathGrey, const Eigen::Matrix3d &warp, const Eigen::Vector2d &m,
                            cv::Point2f &p, const cv::Mat &frame, int radius, double minScore);

} // namespace vmserv
