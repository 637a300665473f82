#include "vmserv/control/visibility.hpp"

#include "vmserv/control/guided_matching.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <opencv2/core/utility.hpp>

namespace vmserv {

namespace {
// Below this many points, spreading the re-measurement over threads costs more than it saves.
constexpr std::size_t kParallelMinPoints = 32;
// A re-measured track whose patch is not found near it is dropped when this share of them or
// more is not found: something covers part of the view (an occluder; the KLT may follow its edge).
// Fewer misses are viewpoint changes of a patch that the KLT still follows (at most 6 % a step
// on the mobile base's and the arm's runs, 1-3 % typically), kept as they are.
constexpr double kOccludedShare = 0.1;
} // namespace

int VisibleSet::count(const std::vector<long> &ids) const {
  int c = 0;
  for (long id : ids)
    c += positionOf.count(id) ? 1 : 0;
  return c;
}

Visibility::Visibility(const ImagePathData &path, const VisibilityPotential &freeArea,
                       const VisibilityParams &params)
    : m_path(path)
    , m_free(freeArea)
    , m_params(params) {}

Remeasured Visibility::remeasure(int image, TrackSet &tracks, const ViewGeometry &geometry,
                                 const cv::Mat &frame) const {
  const PathImage &im = m_path.image(image);
  if (im.grey.empty() || m_params.refineRadius <= 0)
    return {};
  struct Job {
    std::size_t track;
    int row;
    Eigen::Matrix3d warp;
    cv::Point2f at;
    bool found;
  };
  std::vector<Job> jobs;
  jobs.reserve(tracks.size());
  for (std::size_t k = 0; k < tracks.size(); ++k) {
    const int row = m_path.rowOf(image, tracks.ids[k]);
    if (row < 0)
      continue;
    const std::optional<Eigen::Matrix3d> warp = geometry.localWarp(image, row);
    if (warp)
      jobs.push_back({k, row, *warp, tracks.points[k], false});
  }
  // Each point is searched for on its own (the search's buffers are per thread): the points are
  // spread over the cores as OpenCV spreads KLT's, with the same result as one after the other.
  auto search = [&](const cv::Range &range) {
    for (int j = range.start; j < range.end; ++j) {
      Job &job = jobs[j];
      job.found = refineByGuidedMatching(im.grey, job.warp, im.pixels.row(job.row).transpose(), job.at, frame,
                                         3, m_params.refineMinScore);
    }
  };
  const cv::Range all(0, static_cast<int>(jobs.size()));
  if (jobs.size() >= kParallelMinPoints)
    cv::parallel_for_(all, search);
  else
    search(all);
  Remeasured out;
  for (const Job &job : jobs) {
    out.searched.push_back(tracks.ids[job.track]);
    if (job.found)
      tracks.points[job.track] = job.at;
    else
      out.failed.push_back(tracks.ids[job.track]);
  }
  std::sort(out.searched.begin(), out.searched.end());
  std::sort(out.failed.begin(), out.failed.end());
  return out;
}

int Visibility::dropHidden(std::vector<long> &ids, std::vector<cv::Point2f> &points,
                           std::vector<int> *sources, const Remeasured &r) {
  auto in = [](const std::vector<long> &sorted, long id) {
    return std::binary_search(sorted.begin(), sorted.end(), id);
  };
  std::size_t searched = 0, failed = 0;
  for (long id : ids) {
    searched += in(r.searched, id) ? 1 : 0;
    failed += in(r.failed, id) ? 1 : 0;
  }
  if (failed == 0 || static_cast<double>(failed) < kOccludedShare * static_cast<double>(searched))
    return 0;
  std::size_t kept = 0;
  for (std::size_t k = 0; k < ids.size(); ++k) {
    if (in(r.failed, ids[k]))
      continue;
    ids[kept] = ids[k];
    points[kept] = points[k];
    if (sources)
      (*sources)[kept] = (*sources)[k];
    ++kept;
  }
  const int dropped = static_cast<int>(ids.size() - kept);
  ids.resize(kept);
  points.resize(kept);
  if (sources)
    sources->resize(kept);
  return dropped;
}

int Visibility::removeLeaving(TrackSet &tracks, int behind) const {
  const double keep = 0.5 * m_params.freeMarginPx;
  int removed = tracks.removeIf([&](std::size_t k) {
    const double u = tracks.points[k].x, v = tracks.points[k].y;
    return u < m_free.uMin - keep || u > m_free.uMax + keep || v < m_free.vMin - keep ||
           v > m_free.vMax + keep;
  });
  // The tracker's capacity: when it is nearly full, the tracks of points that no image from the
  // current one on holds make room for the points ahead; such points are not added again.
  if (static_cast<int>(tracks.size()) > (3 * m_params.maxTracked) / 4)
    removed += tracks.removeIf([&](std::size_t k) { return m_path.lastImageOf(tracks.ids[k]) < behind; });
  return removed;
}

void Visibility::addEntering(TrackSet &tracks, const ViewGeometry &geometry, const cv::Mat &frame, int focus,
                             int behind, VisibilityChanges &changes) const {
  const int N = m_path.last();
  std::vector<char> tracked(m_path.numPoints(), 0); // by the points' indices
  for (long id : tracks.ids) {
    const int point = m_path.pointIndex(id);
    if (point >= 0)
      tracked[point] = 1;
  }
  std::vector<int> order(N + 1);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    if ((a >= focus) != (b >= focus))
      return a >= focus;
    if (geometry.isDirect(a) != geometry.isDirect(b))
      return geometry.isDirect(a);
    return std::abs(a - focus) < std::abs(b - focus);
  });
  const bool refine = m_params.refineRadius > 0;
  for (int i : order) {
    if (!geometry.known(i))
      continue;
    const PathImage &im = m_path.image(i);
    for (Eigen::Index r = 0; r < im.pixels.rows(); ++r) {
      if (static_cast<int>(tracks.size()) >= m_params.maxTracked)
        break;
      const int point = m_path.pointOfRow(i, static_cast<int>(r));
      if (tracked[point] || m_path.lastImageOfRow(i, static_cast<int>(r)) < behind)
        continue; // tracked already, or behind the camera along the path
      Eigen::Vector2d p;
      if (!geometry.predict(i, static_cast<int>(r), p) || !m_free.contains(p.x(), p.y()))
        continue;
      cv::Point2f q(static_cast<float>(p.x()), static_cast<float>(p.y()));
      if (refine && !im.grey.empty()) {
        const std::optional<Eigen::Matrix3d> warp = geometry.localWarp(i, static_cast<int>(r));
        if (!warp || !refineByGuidedMatching(im.grey, *warp, im.pixels.row(r).transpose(), q, frame,
                                             m_params.refineRadius, m_params.refineMinScore)) {
          ++changes.rejected;
          continue;
        }
      }
      tracks.add(im.ids[r], q, i);
      tracked[point] = 1;
      ++changes.added;
    }
  }
}

void Visibility::measure(const TrackSet &tracks, VisibleSet &visible) const {
  visible.positionOf.clear();
  for (std::size_t k = 0; k < tracks.size(); ++k)
    if (m_free.contains(tracks.points[k].x, tracks.points[k].y))
      visible.positionOf.emplace(tracks.ids[k], tracks.points[k]);
  // card(V_i) from the visible points' holders: a few images a point, instead of a look-up of
  // every point of every path image
  visible.perImage.assign(m_path.numImages(), 0);
  for (const auto &entry : visible.positionOf)
    for (int i : m_path.imagesOf(entry.first))
      ++visible.perImage[i];
}

} // namespace vmserv
