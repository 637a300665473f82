#include "vmserv/control/controller.hpp"

#include "controller_impl.hpp"

#include "vmserv/control/feature_tracker.hpp"
#include "vmserv/control/interaction.hpp"
#include "vmserv/geometry/homography.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace vmserv {

double saturateTwist(Vector6 &twist, double maxLinear, double maxAngular) {
  if (!twist.allFinite()) {
    twist.setZero();
    return 0.0;
  }
  const double v = twist.head<3>().norm(), w = twist.tail<3>().norm();
  double scale = 1.0;
  if (v > maxLinear)
    scale = std::min(scale, maxLinear / v);
  if (w > maxAngular)
    scale = std::min(scale, maxAngular / w);
  twist *= scale;
  return scale;
}

namespace detail {

Eigen::Vector3d transferPixel(const Eigen::Matrix3d &G, double u, double v, bool &ok) {
  const Eigen::Vector3d q = G * Eigen::Vector3d(u, v, 1.0);
  ok = q.z() > 1e-12; // the normalized (det > 0) homography keeps w > 0 in front of the camera
  return ok ? Eigen::Vector3d(q.x() / q.z(), q.y() / q.z(), 1.0) : Eigen::Vector3d::Zero();
}

Eigen::MatrixXd pseudoInverse(const Eigen::MatrixXd &A, double &cond) {
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd s = svd.singularValues();
  cond =
      (s.size() && s(s.size() - 1) > 0.0) ? s(0) / s(s.size() - 1) : std::numeric_limits<double>::infinity();
  const double tol = 1e-9 * (s.size() ? s(0) : 0.0);
  Eigen::VectorXd inv(s.size());
  for (Eigen::Index i = 0; i < s.size(); ++i)
    inv(i) = s(i) > tol ? 1.0 / s(i) : 0.0;
  return svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose();
}

// Guided matching of the point m of path image i in the current frame, near its prediction p: the
// path image's patch around m, warped by the local shape of tG_i and centred on p, is searched for
// around p (NCC, sub-pixel peak). The warp is re-anchored so that m maps onto p, so an error of
// tG_i in translation does not bias the result. Returns false if the patch is flat or not found.
bool refinePrediction(const cv::Mat &pathGrey, const Eigen::Matrix3d &tGi, const Eigen::Vector2d &m,
                      cv::Point2f &p, const cv::Mat &frame, int radius, double minScore) {
  const int half = 7, side = 2 * half + 1;
  const int cx = static_cast<int>(std::lround(p.x)), cy = static_cast<int>(std::lround(p.y));
  const int x0 = cx - half - radius, y0 = cy - half - radius, roi = side + 2 * radius;
  if (x0 < 0 || y0 < 0 || x0 + roi > frame.cols || y0 + roi > frame.rows)
    return false;
  const Eigen::Vector3d q = tGi * Eigen::Vector3d(m.x(), m.y(), 1.0);
  if (!(q.z() > 1e-12))
    return false;
  Eigen::Matrix3d anchor = Eigen::Matrix3d::Identity(); // moves tG_i(m) onto (cx, cy)
  anchor(0, 2) = cx - q.x() / q.z();
  anchor(1, 2) = cy - q.y() / q.z();
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity(); // template pixel -> current frame pixel
  shift(0, 2) = cx - half;
  shift(1, 2) = cy - half;
  const Eigen::Matrix3d M = (anchor * tGi).inverse() * shift; // template pixel -> path image pixel
  cv::Mat Mcv(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      Mcv.at<double>(r, c) = M(r, c);
  cv::Mat templ;
  cv::warpPerspective(pathGrey, templ, Mcv, cv::Size(side, side), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                      cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::Scalar mean, stdev;
  cv::meanStdDev(templ, mean, stdev);
  if (stdev[0] < 2.0)
    return false;
  cv::Mat score;
  cv::matchTemplate(frame(cv::Rect(x0, y0, roi, roi)), templ, score, cv::TM_CCOEFF_NORMED);
  double best;
  cv::Point at;
  cv::minMaxLoc(score, nullptr, &best, nullptr, &at);
  if (!(best >= minScore))
    return false;
  auto peak = [](float a, float b, float c) {
    const float den = a - 2.0f * b + c;
    return std::abs(den) > 1e-6f ? std::clamp(0.5f * (a - c) / den, -0.5f, 0.5f) : 0.0f;
  };
  float dx = 0.0f, dy = 0.0f;
  if (at.x > 0 && at.x < score.cols - 1)
    dx = peak(score.at<float>(at.y, at.x - 1), score.at<float>(at.y, at.x), score.at<float>(at.y, at.x + 1));
  if (at.y > 0 && at.y < score.rows - 1)
    dy = peak(score.at<float>(at.y - 1, at.x), score.at<float>(at.y, at.x), score.at<float>(at.y + 1, at.x));
  p.x = static_cast<float>(cx + at.x - radius) + dx;
  p.y = static_cast<float>(cy + at.y - radius) + dy;
  return true;
}

StepResult stopped(StepResult res, ControllerStatus status, const std::string &why, int numTracked) {
  res.status = status;
  res.message = why;
  res.twist.setZero();
  res.numTracked = numTracked;
  return res;
}

StepResult finished(StepResult res, ControllerStatus status, const ControllerParams &p, bool stalled,
                    int numTracked) {
  res.saturation = saturateTwist(res.twist, p.maxLinearSpeed, p.maxAngularSpeed);
  if (res.saturation == 0.0)
    return stopped(res, ControllerStatus::NumericalFailure, "the law gave a non-finite twist: stopped",
                   numTracked);
  if (stalled) {
    std::ostringstream os;
    os << "no progress for " << p.stallSteps << " steps: stopped";
    return stopped(res, ControllerStatus::Stalled, os.str(), numTracked);
  }
  res.status = status;
  return res;
}

} // namespace detail

using detail::pseudoInverse;
using detail::refinePrediction;
using detail::transferPixel;

Controller::Controller(ImagePathData path, ControllerParams params)
    : m_path(std::move(path))
    , m_params(params) {
  m_params.validate();
  const CameraIntrinsics &cam = m_path.camera();
  m_potential =
      VisibilityPotential::freeArea(cam.width, cam.height, m_params.freeMarginPx, m_params.k, m_params.t);
  TrackerParams tp;
  tp.window = m_params.kltWindow;
  tp.levels = m_params.kltLevels;
  tp.minEig = m_params.kltMinEig;
  tp.maxFeatures = m_params.maxTracked;
  tp.minNcc = m_params.minNcc;
  m_impl = std::make_unique<Impl>(tp);
  reset();
}

Controller::~Controller() = default;

void Controller::reset() {
  TrackerParams tp;
  tp.window = m_params.kltWindow;
  tp.levels = m_params.kltLevels;
  tp.minEig = m_params.kltMinEig;
  tp.maxFeatures = m_params.maxTracked;
  tp.minNcc = m_params.minNcc;
  m_impl = std::make_unique<Impl>(tp);
  m_impl->noise.seed(m_params.seed);
  const int n = m_path.numImages();
  m_impl->tG.assign(n, std::nullopt);
  m_impl->direct.assign(n, false);
  m_impl->lastMotion.assign(n, std::nullopt);
}

std::vector<TrackedPoint> Controller::trackedPoints() const {
  std::vector<TrackedPoint> out;
  for (std::size_t i = 0; i < m_impl->ids.size(); ++i)
    out.push_back({m_impl->ids[i], m_impl->pts[i].x, m_impl->pts[i].y, m_impl->sources[i]});
  return out;
}

Points2 Controller::reprojected(int i) const {
  if (i < 0 || i >= m_path.numImages())
    throw InvalidInput("reprojected: image index out of range");
  if (!m_impl->tG[i])
    return Points2(0, 2);
  const Points2 &src = m_path.image(i).pixels;
  Points2 out(src.rows(), 2);
  Eigen::Index n = 0;
  for (Eigen::Index r = 0; r < src.rows(); ++r) {
    bool ok;
    const Eigen::Vector3d p = transferPixel(*m_impl->tG[i], src(r, 0), src(r, 1), ok);
    if (!ok)
      continue;
    out(n, 0) = p.x();
    out(n, 1) = p.y();
    ++n;
  }
  out.conservativeResize(n, 2);
  return out;
}

bool Controller::isDirect(int i) const {
  return m_impl->direct.at(i);
}

std::optional<Eigen::Matrix3d> Controller::currentHomography(int i) const {
  return m_impl->tG.at(i);
}

StepResult Controller::step(const unsigned char *data, int width, int height, std::size_t rowStride) {
  Impl &S = *m_impl;
  StepResult res;
  res.step = S.step++;
  const CameraIntrinsics &cam = m_path.camera();
  const int N = m_path.last();
  auto stop = [&](ControllerStatus st, const std::string &why) {
    return detail::stopped(res, st, why, static_cast<int>(S.ids.size()));
  };
  if (data == nullptr || width <= 0 || height <= 0)
    return stop(ControllerStatus::InvalidInput, "image: empty");
  if (width != cam.width || height != cam.height) {
    std::ostringstream os;
    os << "image: size " << width << "x" << height << " differs from the camera's " << cam.width << "x"
       << cam.height;
    return stop(ControllerStatus::InvalidInput, os.str());
  }
  if (rowStride < static_cast<std::size_t>(width))
    return stop(ControllerStatus::InvalidInput, "image: row stride smaller than the width");
  if (S.converged)
    return stop(ControllerStatus::Converged, "");
  if (S.stalled)
    return stop(ControllerStatus::Stalled, "no progress: stopped (reset to start again)");

  const cv::Mat frame = cv::Mat(height, width, CV_8UC1, const_cast<unsigned char *>(data), rowStride).clone();

  // ---- 1. tracking (or initialization on psi_0) -------------------------------------------------
  std::vector<long> ids;
  std::vector<cv::Point2f> pts;
  std::vector<int> sources;
  std::unordered_map<long, int> srcOf;
  for (std::size_t i = 0; i < S.ids.size(); ++i)
    srcOf[S.ids[i]] = S.sources[i];
  int removed = 0;
  if (!S.initialized) {
    // The first frame is the initial image psi_0: tG_i = 0G_i.
    for (int i = 0; i <= N; ++i) {
      S.tG[i] = m_path.between(0, i);
      S.direct[i] = (i == 0);
    }
    const PathImage &im0 = m_path.image(0);
    for (Eigen::Index r = 0; r < im0.pixels.rows(); ++r)
      if (m_potential.contains(im0.pixels(r, 0), im0.pixels(r, 1))) {
        ids.push_back(im0.ids[r]);
        pts.emplace_back(static_cast<float>(im0.pixels(r, 0)), static_cast<float>(im0.pixels(r, 1)));
        sources.push_back(0);
      }
  } else {
    std::vector<long> tIds;
    std::vector<cv::Point2f> tPts;
    S.tracker.track(S.lastImage, S.pts, S.ids, frame, tIds, tPts);
    if (m_params.trackingNoisePx > 0.0) {
      std::normal_distribution<float> g(0.0f, static_cast<float>(m_params.trackingNoisePx));
      for (cv::Point2f &q : tPts) {
        q.x += g(S.noise);
        q.y += g(S.noise);
      }
    }
    res.numLost = static_cast<int>(S.ids.size() - tIds.size());
    removed += res.numLost;
    if (static_cast<int>(tIds.size()) < m_params.minTracked) {
      std::ostringstream os;
      os << "only " << tIds.size() << " points tracked (minimum " << m_params.minTracked
         << "): stopped, waiting for them";
      res.numRemoved = removed;
      return stop(ControllerStatus::FeaturesLost, os.str());
    }
    // Final stage: the points of the desired image are measured against psi_N itself (guided
    // matching from their KLT position), so that KLT drift does not bias X.
    if (S.finalStage && S.tG[N] && !m_path.image(N).grey.empty() && m_params.refineRadius > 0) {
      for (std::size_t k = 0; k < tIds.size(); ++k) {
        const int row = m_path.rowOf(N, tIds[k]);
        if (row < 0)
          continue;
        cv::Point2f q = tPts[k];
        if (refinePrediction(m_path.image(N).grey, *S.tG[N], m_path.image(N).pixels.row(row).transpose(), q,
                             frame, 3, m_params.refineMinScore))
          tPts[k] = q;
      }
    }
    // ---- 2. current collineations: direct where card(V_i) >= N_h --------------------------------
    std::vector<std::optional<Eigen::Matrix3d>> tG(N + 1);
    std::vector<bool> direct(N + 1, false);
    std::vector<int> support(N + 1, 0);
    std::vector<char> outlier(tIds.size(), 0);
    int numDirect = 0;
    for (int i = 0; i <= N; ++i) {
      std::vector<int> rows, tracks;
      for (std::size_t k = 0; k < tIds.size(); ++k) {
        const int r = m_path.rowOf(i, tIds[k]);
        if (r >= 0) {
          rows.push_back(r);
          tracks.push_back(static_cast<int>(k));
        }
      }
      if (static_cast<int>(rows.size()) < m_params.nH)
        continue;
      Points2 pb(rows.size(), 2), pa(rows.size(), 2);
      for (std::size_t k = 0; k < rows.size(); ++k) {
        pb.row(k) = m_path.image(i).pixels.row(rows[k]);
        pa(k, 0) = tPts[tracks[k]].x;
        pa(k, 1) = tPts[tracks[k]].y;
      }
      RansacOptions ro;
      ro.thresholdPx = m_params.ransacThresholdPx;
      ro.seed = m_params.seed + 7919u * static_cast<std::uint32_t>(i);
      ro.minInliers = m_params.nH;
      ro.maxIterations = 500;
      try {
        const HomographyFit fit = estimateHomography(pb, pa, ro);
        tG[i] = normalizeCollineation(fit.aGb);
        direct[i] = true;
        support[i] = fit.numInliers;
        ++numDirect;
        for (std::size_t k = 0; k < rows.size(); ++k)
          if (!fit.inliers[k])
            outlier[tracks[k]] = 1;
      } catch (const InvalidInput &) {
        // degenerate or no consensus for this image: it will be composed
      }
    }
    if (numDirect == 0) {
      // No image has N_h of its own points tracked: estimate tG_b for the image b with the most,
      // from every track, each transferred into psi_b from the image it came from (eq. 4 applied
      // to the measurements rather than to the collineations).
      int b = 0, most = -1;
      for (int i = 0; i <= N; ++i) {
        int c = 0;
        for (long id : tIds)
          c += m_path.rowOf(i, id) >= 0 ? 1 : 0;
        if (c > most) {
          most = c;
          b = i;
        }
      }
      std::vector<int> tracks;
      std::vector<Eigen::Vector2d> refs;
      for (std::size_t k = 0; k < tIds.size(); ++k) {
        int src = m_path.rowOf(b, tIds[k]) >= 0 ? b : -1;
        if (src < 0) {
          const auto it = srcOf.find(tIds[k]);
          if (it != srcOf.end() && m_path.rowOf(it->second, tIds[k]) >= 0)
            src = it->second;
        }
        if (src < 0)
          continue;
        const int row = m_path.rowOf(src, tIds[k]);
        bool ok = true;
        const Eigen::Vector3d q =
            src == b ? Eigen::Vector3d(m_path.image(b).pixels(row, 0), m_path.image(b).pixels(row, 1), 1.0)
                     : transferPixel(m_path.between(b, src), m_path.image(src).pixels(row, 0),
                                     m_path.image(src).pixels(row, 1), ok);
        if (!ok)
          continue;
        tracks.push_back(static_cast<int>(k));
        refs.emplace_back(q.x(), q.y());
      }
      if (static_cast<int>(tracks.size()) >= m_params.minTracked) {
        Points2 pb(tracks.size(), 2), pa(tracks.size(), 2);
        for (std::size_t k = 0; k < tracks.size(); ++k) {
          pb.row(k) = refs[k].transpose();
          pa(k, 0) = tPts[tracks[k]].x;
          pa(k, 1) = tPts[tracks[k]].y;
        }
        RansacOptions ro;
        ro.thresholdPx = m_params.ransacThresholdPx;
        ro.seed = m_params.seed + 104729u;
        ro.minInliers = m_params.minTracked;
        ro.maxIterations = 500;
        try {
          const HomographyFit fit = estimateHomography(pb, pa, ro);
          tG[b] = normalizeCollineation(fit.aGb);
          direct[b] = true;
          numDirect = 1;
          for (std::size_t k = 0; k < tracks.size(); ++k)
            if (!fit.inliers[k])
              outlier[tracks[k]] = 1;
        } catch (const InvalidInput &) {
        }
      }
    }
    res.numDirect = numDirect;
    if (numDirect == 0) {
      res.numRemoved = removed;
      return stop(ControllerStatus::CollineationFailed,
                  "no path image has a consistent set of tracked points: stopped");
    }
    // ---- composed collineations (eq. 4): from the nearest direct one, preferring l < i ---------
    for (int i = 0; i <= N; ++i) {
      if (direct[i])
        continue;
      int best = -1;
      for (int d = 1; d <= N && best < 0; ++d) {
        if (i - d >= 0 && direct[i - d])
          best = i - d;
        else if (i + d <= N && direct[i + d])
          best = i + d;
      }
      tG[i] = normalizeCollineation(*tG[best] * m_path.between(best, i));
    }
    // robust rejection of tracks that disagree with the collineations
    for (std::size_t k = 0; k < tIds.size(); ++k) {
      if (outlier[k]) {
        ++removed;
        ++res.numOutliers;
        continue;
      }
      ids.push_back(tIds[k]);
      pts.push_back(tPts[k]);
      const auto it = srcOf.find(tIds[k]);
      sources.push_back(it == srcOf.end() ? 0 : it->second);
    }
    S.tG = tG;
    S.direct = direct;
  }

  // ---- 3. visible features update: leave C_free -> removed; reprojections entering it -> added --
  // Drops the tracks for which drop(k) holds; counts them as removed (and left).
  auto dropTracks = [&](auto drop) {
    std::size_t kept = 0;
    for (std::size_t k = 0; k < ids.size(); ++k) {
      if (drop(k)) {
        ++removed;
        ++res.numLeft;
        continue;
      }
      ids[kept] = ids[k];
      pts[kept] = pts[k];
      sources[kept] = sources[k];
      ++kept;
    }
    ids.resize(kept);
    pts.resize(kept);
    sources.resize(kept);
  };
  const double keep = 0.5 * m_params.freeMarginPx; // hysteresis: removed a little outside C_free
  dropTracks([&](std::size_t k) {
    const double u = pts[k].x, v = pts[k].y;
    return u < m_potential.uMin - keep || u > m_potential.uMax + keep || v < m_potential.vMin - keep ||
           v > m_potential.vMax + keep;
  });
  // The tracker's capacity: when it is nearly full, the tracks of points that no image from the
  // current one on holds make room for the points ahead; such points are not added again.
  const int focus = std::min(N, std::max(S.focus, 0));
  const int behind = std::min(N, std::max(S.behind, 0));
  if (static_cast<int>(ids.size()) > (3 * m_params.maxTracked) / 4)
    dropTracks([&](std::size_t k) { return m_path.lastImageOf(ids[k]) < behind; });
  std::unordered_set<long> tracked(ids.begin(), ids.end());
  // Order of the images to reproject from: upcoming before past ones, direct before composed,
  // the nearest to the focus first.
  std::vector<int> order(N + 1);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    if ((a >= focus) != (b >= focus))
      return a >= focus;
    if (S.direct[a] != S.direct[b])
      return static_cast<bool>(S.direct[a]);
    return std::abs(a - focus) < std::abs(b - focus);
  });
  int added = 0;
  for (int i : order) {
    if (!S.tG[i])
      continue;
    const PathImage &im = m_path.image(i);
    for (Eigen::Index r = 0; r < im.pixels.rows(); ++r) {
      if (static_cast<int>(ids.size()) >= m_params.maxTracked)
        break;
      const long id = im.ids[r];
      if (tracked.count(id) || m_path.lastImageOf(id) < behind)
        continue; // tracked already, or behind the camera along the path
      bool ok;
      const Eigen::Vector3d p = transferPixel(*S.tG[i], im.pixels(r, 0), im.pixels(r, 1), ok);
      if (!ok || !m_potential.contains(p.x(), p.y()))
        continue;
      cv::Point2f q(static_cast<float>(p.x()), static_cast<float>(p.y()));
      if (m_params.refineRadius > 0 && !im.grey.empty() &&
          !refinePrediction(im.grey, *S.tG[i], im.pixels.row(r).transpose(), q, frame, m_params.refineRadius,
                            m_params.refineMinScore)) {
        ++res.numRejected;
        continue;
      }
      ids.push_back(id);
      pts.push_back(q);
      sources.push_back(i);
      tracked.insert(id);
      ++added;
    }
  }
  if (!S.initialized)
    S.initialized = true;
  S.lastImage = frame;
  S.ids = ids;
  S.pts = pts;
  S.sources = sources;
  res.numAdded = added;
  res.numRemoved = removed;
  res.numTracked = static_cast<int>(ids.size());

  // V_i: tracked points of I_i inside C_free
  S.visible.clear();
  for (std::size_t k = 0; k < ids.size(); ++k)
    if (m_potential.contains(pts[k].x, pts[k].y))
      S.visible.emplace(ids[k], pts[k]);
  const std::unordered_map<long, cv::Point2f> &posOf = S.visible;
  res.visiblePerImage.assign(N + 1, 0);
  for (int i = 0; i <= N; ++i)
    for (long id : m_path.image(i).ids)
      if (posOf.count(id))
        ++res.visiblePerImage[i];

  // ---- 4. interest point set selection: i* = max i with card(V_i & M_i) >= N_M ------------------
  int iStar = -1;
  for (int i = 0; i < N; ++i) {
    int c = 0;
    for (long id : m_path.matchingSet(i))
      c += posOf.count(id) ? 1 : 0;
    if (c >= m_params.nM)
      iStar = i;
  }
  res.iStar = iStar;
  if (m_params.method != Method::Proposed)
    return baselineStep(res);

  auto finish = [&](ControllerStatus st) {
    return detail::finished(res, st, m_params, S.stalled, static_cast<int>(S.ids.size()));
  };

  // ---- 7. desired position convergence: hybrid servo on X ---------------------------------------
  // Enough points of the desired image are visible: at least final_min_points, or all of M_{N-1}
  // when that set is smaller.
  const int visibleDesired = res.visiblePerImage[N];
  const int needDesired =
      std::min(m_params.finalMinPoints, std::max(4, static_cast<int>(m_path.matchingSet(N - 1).size())));
  if (!S.finalStage && visibleDesired >= needDesired)
    S.finalStage = true;
  if (S.finalStage) {
    std::string why;
    const std::optional<PlanarMotion> m = S.decompose(N, *S.tG[N], cam, why);
    if (!m)
      return stop(ControllerStatus::CollineationFailed, "final stage: " + why);
    const Vector6 X = partialPose(*m);
    res.errorNorm = X.norm();
    res.attracted = N;
    S.focus = N;
    S.behind = N - 1;
    if (S.convergence(X, m_params))
      return stop(ControllerStatus::Converged, "");
    res.twist.head<3>() = -m_params.finalGain * m_params.planeDistance * X.head<3>();
    res.twist.tail<3>() = -m_params.finalGain * X.tail<3>();
    S.progress(2 * N + 1, X.norm(), m_params.stallSteps);
    res.conditionNumber = 1.0;
    return finish(ControllerStatus::FinalApproach);
  }

  // ---- 5. attractive force of the visibility potential -----------------------------------------
  int a;
  if (m_params.mode == ControlMode::Paper) {
    a = std::max(iStar, 0);
  } else {
    a = std::min(N - 1, std::max(iStar + 1, S.reached + 1));
  }
  const int r = a + 1; // the reference image: M_a's points belong to I_{a+1}
  S.focus = r;
  S.behind = std::max(0, iStar);
  const std::vector<long> &Ma = m_path.matchingSet(a);
  res.attracted = a;
  res.numAttracted = static_cast<int>(Ma.size());
  if (Ma.empty())
    return stop(ControllerStatus::FeaturesLost, "the attracted matching set is empty");
  const Eigen::Matrix3d Gr = *S.tG[r];
  Points2 pix(Ma.size(), 2);
  int visibleA = 0;
  Eigen::Index n = 0;
  for (long id : Ma) {
    const auto it = posOf.find(id);
    if (it != posOf.end()) {
      pix(n, 0) = it->second.x;
      pix(n, 1) = it->second.y;
      ++visibleA;
    } else {
      const int row = m_path.rowOf(r, id);
      bool ok;
      const Eigen::Vector3d p =
          transferPixel(Gr, m_path.image(r).pixels(row, 0), m_path.image(r).pixels(row, 1), ok);
      if (!ok)
        continue;
      pix(n, 0) = p.x();
      pix(n, 1) = p.y();
    }
    ++n;
  }
  pix.conservativeResize(n, 2);
  res.numAttractedVisible = visibleA;
  if (n == 0)
    return stop(ControllerStatus::NonPositiveDepth,
                "every point of the attracted set maps behind the camera");
  Points2 grad;
  const double V = m_potential.evaluate(pix, &grad);
  res.potential = V;

  // the decomposition of tH_r gives the depth ratios (and, in default mode, the held DOF)
  std::string why;
  const std::optional<PlanarMotion> decomposed = S.decompose(r, Gr, cam, why);
  if (!decomposed)
    return stop(ControllerStatus::CollineationFailed, "potential stage: " + why);
  const PlanarMotion &m = *decomposed;
  const Points2 metric = cam.toMetric(pix);
  Eigen::VectorXd rho;
  try {
    rho = depthRatios(m, metric);
  } catch (const InvalidInput &e) {
    return stop(ControllerStatus::NonPositiveDepth, e.what());
  }
  const Eigen::MatrixXd L = interactionMatrix(metric, rho, m_params.planeDistance);
  Eigen::VectorXd gm(2 * n);
  for (Eigen::Index j = 0; j < n; ++j) {
    gm(2 * j) = cam.px * grad(j, 0);
    gm(2 * j + 1) = cam.py * grad(j, 1);
  }
  double cond = 0.0;
  if (m_params.mode == ControlMode::Paper) {
    res.twist = -m_params.eps * pseudoInverse(L, cond) * gm;
  } else {
    // Addition 1 (docs/method.md): only (vx, vy, wz) follow the potential; with the full 6-DOF
    // pseudo-inverse, rotations about x and y are the cheapest answer for far points and the
    // camera tilts and dives.
    Eigen::MatrixXd Ls(L.rows(), m_params.potentialYaw ? 3 : 2);
    Ls.col(0) = L.col(0);
    Ls.col(1) = L.col(1);
    if (m_params.potentialYaw)
      Ls.col(2) = L.col(5);
    const Eigen::VectorXd tsub = -m_params.eps * pseudoInverse(Ls, cond) * gm;
    const Eigen::Vector3d ts(tsub(0), tsub(1), m_params.potentialYaw ? tsub(2) : 0.0);
    // Addition 2: (vz, wx, wy) keep the camera facing the plane at the next view's altitude,
    // from the decomposition of tH_r (scale-free): n_t -> e_z and d_t / d_r -> 1.
    const Eigen::Vector3d nt = m.R * m.n;
    const double ratio = 1.0 + nt.dot(m.tOverD);
    res.twist << ts(0), ts(1), m_params.holdGain * m_params.planeDistance * (ratio - 1.0),
        -m_params.holdGain * nt.y(), m_params.holdGain * nt.x(), ts(2);
    // Stall breaker: the attracted set is reached when all of it is visible, or when the potential
    // has stopped decreasing for breakSteps steps; the next set is then attracted.
    if (S.potentialOf != a) {
      S.potentialOf = a;
      S.bestPotential = V;
      S.sinceDecrease = 0;
    } else if (V < S.bestPotential - 1e-3) {
      S.bestPotential = V;
      S.sinceDecrease = 0;
    } else {
      ++S.sinceDecrease;
    }
    if ((visibleA == static_cast<int>(Ma.size()) || S.sinceDecrease > m_params.breakSteps) && a < N - 1) {
      S.reached = std::max(S.reached, a);
      S.sinceDecrease = 0;
    }
  }
  res.conditionNumber = cond;
  S.progress(2 * a, V, m_params.stallSteps);
  return finish(ControllerStatus::Running);
}

} // namespace vmserv
