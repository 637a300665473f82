#include "vmserv/control/feature_tracker.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <unordered_map>

#include "vmserv/control/controller_params.hpp"
#include "vmserv/types.hpp"

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <visp3/klt/vpKltOpencv.h>

namespace vmserv {

FeatureTracker::FeatureTracker(const TrackerParams &params)
    : m_params(params)
    , m_klt(std::make_unique<vpKltOpencv>()) {
  paramRule("klt_window").require(params.window, "window"); // KLT allocates window^2 a point
  m_klt->setMaxFeatures(params.maxFeatures);
  m_klt->setWindowSize(params.window);
  m_klt->setPyramidLevels(params.levels);
  m_klt->setMinEigThreshold(params.minEig);
  m_klt->setUseHarris(1);
}

FeatureTracker::~FeatureTracker() = default;

namespace {

void checkImage(const cv::Mat &img, const char *name) {
  if (img.empty() || img.rows <= 0 || img.cols <= 0) {
    std::ostringstream os;
    os << name << ": the image is empty (" << img.rows << "x" << img.cols << ")";
    throw InvalidInput(os.str());
  }
  if (img.type() != CV_8UC1)
    throw InvalidInput(std::string(name) + ": expected an 8-bit grey image");
}

} // namespace

double patchNcc(const cv::Mat &a, cv::Point2f pa, const cv::Mat &b, cv::Point2f pb, int side) {
  cv::Mat qa, qb;
  cv::getRectSubPix(a, cv::Size(side, side), pa, qa, CV_32F);
  cv::getRectSubPix(b, cv::Size(side, side), pb, qb, CV_32F);
  cv::Scalar ma, sa, mb, sb;
  cv::meanStdDev(qa, ma, sa);
  cv::meanStdDev(qb, mb, sb);
  if (sa[0] < 1.0 || sb[0] < 1.0)
    return -1.0; // flat: nothing to track
  const double n = static_cast<double>(side) * side;
  const double cov = (qa - ma[0]).dot(qb - mb[0]) / n;
  return cov / (sa[0] * sb[0]);
}

void FeatureTracker::track(const cv::Mat &reference, const std::vector<cv::Point2f> &points,
                           const std::vector<long> &ids, const cv::Mat &current, std::vector<long> &outIds,
                           std::vector<cv::Point2f> &outPoints, const Alongside &alongside) {
  outIds.clear();
  outPoints.clear();
  if (ids.size() != points.size()) {
    std::ostringstream os;
    os << "ids: " << ids.size() << " ids for " << points.size() << " points";
    throw InvalidInput(os.str());
  }
  // KLT spins without end on an empty image: every check comes before it.
  checkImage(reference, "reference");
  checkImage(current, "current");
  if (reference.size() != current.size()) {
    std::ostringstream os;
    os << "current: the image is " << current.rows << "x" << current.cols << ", the reference "
       << reference.rows << "x" << reference.cols << ": both must have one size";
    throw InvalidInput(os.str());
  }
  if (m_params.window > std::min(reference.rows, reference.cols)) {
    std::ostringstream os;
    os << "window: " << m_params.window << " px is larger than the " << reference.cols << "x"
       << reference.rows << " images";
    throw InvalidInput(os.str());
  }
  for (std::size_t i = 0; i < points.size(); ++i)
    if (!(std::isfinite(points[i].x) && std::isfinite(points[i].y))) {
      std::ostringstream os;
      os << "points: row " << i << " is not a finite single-precision pixel position";
      throw InvalidInput(os.str());
    }
  if (points.empty())
    return;
  std::lock_guard<std::mutex> lock(m_mutex);
  std::unordered_map<long, cv::Point2f> before;
  for (std::size_t i = 0; i < ids.size(); ++i)
    before.emplace(ids[i], points[i]);
  m_klt->initTracking(reference, points, ids);
  m_klt->track(current);
  const std::vector<cv::Point2f> pts = m_klt->getFeatures();
  const std::vector<long> kept = m_klt->getFeaturesId();
  const float border = 0.5f * m_params.patch + 1.0f;
  std::vector<long> &candidateIds = m_candidateIds;
  std::vector<cv::Point2f> &candidates = m_candidates, &sources = m_sources;
  candidateIds.clear();
  candidates.clear();
  sources.clear();
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const cv::Point2f &p = pts[i];
    if (!(std::isfinite(p.x) && std::isfinite(p.y)))
      continue;
    if (p.x < border || p.y < border || p.x > current.cols - 1 - border || p.y > current.rows - 1 - border)
      continue;
    const auto it = before.find(kept[i]);
    if (it == before.end())
      continue;
    candidateIds.push_back(kept[i]);
    candidates.push_back(p);
    sources.push_back(it->second);
  }
  auto check = [&] {
    for (std::size_t j = 0; j < candidates.size(); ++j)
      if (patchNcc(reference, sources[j], current, candidates[j], m_params.patch) >= m_params.minNcc) {
        outIds.push_back(candidateIds[j]);
        outPoints.push_back(candidates[j]);
      }
  };
  if (!alongside) {
    check();
    return;
  }
  // the check and the work alongside: two tasks, on two cores when both are free
  cv::parallel_for_(cv::Range(0, 2), [&](const cv::Range &tasks) {
    for (int t = tasks.start; t < tasks.end; ++t)
      if (t == 0)
        check();
      else
        alongside(candidateIds, candidates);
  });
}

} // namespace vmserv
