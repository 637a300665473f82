#include "vmserv/control/controller.hpp"

#include "vmserv/control/convergence_filter.hpp"
#include "vmserv/control/feature_tracker.hpp"
#include "vmserv/control/guided_matching.hpp"
#include "vmserv/control/homography_view_geometry.hpp"
#include "vmserv/control/law_context.hpp"
#include "vmserv/control/matching_set_selection.hpp"
#include "vmserv/control/method_law.hpp"
#include "vmserv/control/progress_monitor.hpp"
#include "vmserv/control/step_outcome.hpp"
#include "vmserv/control/structure_view_geometry.hpp"
#include "vmserv/control/visibility.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <unordered_map>

#include <opencv2/core.hpp>

namespace vmserv {

double saturateTwist(Vector6 &twist, double maxLinear, double maxAngular) {
  if (!twist.allFinite()) {
    twist.setZero();
    return 0.0;
  }
  // stableNorm scales before squaring: |(1e200, 0, 0)| is 1e200, not an overflow to infinity
  const double v = twist.head<3>().stableNorm(), w = twist.tail<3>().stableNorm();
  double scale = 1.0;
  if (v > maxLinear)
    scale = std::min(scale, maxLinear / v);
  if (w > maxAngular)
    scale = std::min(scale, maxAngular / w);
  twist *= scale;
  return scale;
}

namespace {

// Why the frame is unusable, or empty if it is fine.
std::string frameFault(const unsigned char *data, int width, int height, std::size_t rowStride,
                       const CameraIntrinsics &cam) {
  if (data == nullptr || width <= 0 || height <= 0)
    return "image: empty";
  if (width != cam.width || height != cam.height) {
    std::ostringstream os;
    os << "image: size " << width << "x" << height << " differs from the camera's " << cam.width << "x"
       << cam.height;
    return os.str();
  }
  if (rowStride < static_cast<std::size_t>(width))
    return "image: row stride smaller than the width";
  return "";
}

TrackerParams trackerParams(const ControllerParams &p) {
  TrackerParams tp;
  tp.window = p.kltWindow;
  tp.levels = p.kltLevels;
  tp.minEig = p.kltMinEig;
  tp.maxFeatures = p.maxTracked;
  tp.minNcc = p.minNcc;
  return tp;
}

HomographyGeometryParams geometryParams(const ControllerParams &p) {
  return {p.nH, p.minTracked, p.ransacThresholdPx, p.seed};
}

// The view geometry of the path: its local 3D structure when it has one, else the collineations.
std::unique_ptr<ViewGeometry> makeGeometry(const ImagePathData &path, const ControllerParams &p) {
  if (path.hasStructure())
    return std::make_unique<StructureViewGeometry>(
        path, StructureGeometryParams{p.nH, p.minTracked, p.ransacThresholdPx});
  return std::make_unique<HomographyViewGeometry>(path, geometryParams(p));
}

VisibilityParams visibilityParams(const ControllerParams &p) {
  return {p.freeMarginPx, p.maxTracked, p.refineRadius, p.refineMinScore};
}

ConvergenceFilterParams convergenceParams(const ControllerParams &p) {
  return {p.planeDistance, p.convergedTranslation, p.convergedRotationDeg, p.convergedSteps,
          p.convergenceFilter};
}

// The sources of the tracks of \p t: those of the same ids in \p from (0 for an id it has not).
// The tracker keeps the order of the tracks it is given: a walk along \p from finds them, a
// look-up when the order is not kept.
void sourcesFrom(const TrackSet &from, TrackSet &t) {
  t.sources.resize(t.ids.size());
  std::size_t k = 0;
  for (std::size_t j = 0; k < t.ids.size(); ++k, ++j) {
    while (j < from.size() && from.ids[j] != t.ids[k])
      ++j;
    if (j == from.size())
      break; // not in order, or not there: looked up
    t.sources[k] = from.sources[j];
  }
  if (k == t.ids.size())
    return;
  std::unordered_map<long, int> sourceOf;
  for (std::size_t j = 0; j < from.size(); ++j)
    sourceOf[from.ids[j]] = from.sources[j];
  for (k = 0; k < t.ids.size(); ++k) {
    const auto it = sourceOf.find(t.ids[k]);
    t.sources[k] = it == sourceOf.end() ? 0 : it->second;
  }
}

// The first frame must show the initial path image psi_0 where its points are: each is searched
// for within this radius of its own position (the first frame's tracks start there) ...
constexpr int kStartSearchRadiusPx = 4;
// ... and counts as found when its patch matches this well (zero-mean NCC; unrelated texture or
// noise scores far below, a flat frame does not score at all).
constexpr double kStartMinScore = 0.8;

} // namespace

/** The controller's state: one member a stage, and what passes from one frame to the next. */
struct Controller::Impl {
  const ImagePathData &path;
  const ControllerParams &params;
  FeatureTracker tracker;
  std::unique_ptr<ViewGeometry> geometryOwner;
  ViewGeometry &geometry;
  Visibility visibility;
  MatchingSetSelection selection;
  ConvergenceFilter convergence;
  std::unique_ptr<MethodLaw> law; // the method's, chosen once (its robot-dependent parts on setRobot)
  ProgressMonitor progress;
  PerceptionFocus focus;
  TrackSet tracks;   // the tracks of lastImage
  cv::Mat lastImage; // the last good frame
  // Two frame buffers, written in turn: the one that is not lastImage receives the next frame,
  // so that a step copies the caller's image without allocating (and faulting in) 300 KB anew.
  // A step works on the caller's image; the copy is kept for the next one.
  cv::Mat frameBuffers[2];
  int nextBuffer = 0;
  bool frameKept = false; // this step's frame is in frameBuffers[nextBuffer]
  VisibleSet visible;     // V_i of the last frame
  bool initialized = false;
  int step = 0;
  std::mt19937 noise; // fault injection of tracking noise

  Impl(const ImagePathData &p, const ControllerParams &cp, const VisibilityPotential &freeArea,
       const RobotJacobian *robot)
      : path(p)
      , params(cp)
      , tracker(trackerParams(cp))
      , geometryOwner(makeGeometry(p, cp))
      , geometry(*geometryOwner)
      , visibility(p, freeArea, visibilityParams(cp))
      , selection(p, {cp.mode, cp.nM, cp.breakSteps})
      , convergence(convergenceParams(cp))
      , law(makeMethodLaw(p, cp, freeArea, selection, robot))
      , noise(cp.seed) {}

  int numTracks() const { return static_cast<int>(tracks.size()); }

  /** The stages of a step on a checked \p frame. */
  StepResult stages(const cv::Mat &frame, StepResult res) {
    TrackSet current;
    if (!trackAndEstimate(frame, current, res)) // 1-2. tracking, view geometry
      return res;
    updateVisibility(frame, current, res); // 3. C_free, reprojection, V_i
    res.iStar = selection.iStar(visible);  // 4. i*
    LawContext ctx{path, params, geometry, visible, progress, convergence, focus, numTracks()};
    return law->step(ctx, res); // 5-7. the method's law
  }

  /** 1-2. KLT tracking (or the initial image psi_0) and the view geometry; the tracks that
   *  disagree with it are removed. False with res stopped when either fails. */
  bool trackAndEstimate(const cv::Mat &frame, TrackSet &current, StepResult &res) {
    if (!initialized) {
      if (!showsInitialImage(frame, res))
        return false;
      geometry.initializeAtStart(); // the first frame is psi_0: tG_i = 0G_i
      const PathImage &im0 = path.image(0);
      for (Eigen::Index r = 0; r < im0.pixels.rows(); ++r)
        if (visibility.inFreeArea(im0.pixels(r, 0), im0.pixels(r, 1)))
          current.add(im0.ids[r],
                      cv::Point2f(static_cast<float>(im0.pixels(r, 0)), static_cast<float>(im0.pixels(r, 1))),
                      0);
      return true;
    }
    // The images that matter near i*: from the one after the last needed (behind) up to the one
    // the law works toward (focus); the others are composed from them.
    const int first = std::min(focus.focus, focus.behind + 1), last = focus.focus;
    EarlyEstimate early;
    trackPoints(frame, current, first, last, early);
    res.numLost = numTracks() - static_cast<int>(current.size());
    res.numRemoved = res.numLost;
    if (static_cast<int>(current.size()) < params.minTracked) {
      if (early.done) // not this frame's geometry after all
        geometry.restore(*early.before);
      early.done = false;
    }
    if (static_cast<int>(current.size()) < params.minTracked && !reacquire(frame, current)) {
      std::ostringstream os;
      os << "only " << current.size() << " points tracked (minimum " << params.minTracked
         << "): stopped, waiting for them";
      res = stopStep(res, ControllerStatus::FeaturesLost, os.str(), numTracks());
      return false;
    }
    if (remeasuresDesired() && params.trackingNoisePx > 0.0) { // the noisy tracks, once drawn
      const Remeasured r = visibility.remeasure(path.last(), current, geometry, frame);
      const int hidden = Visibility::dropHidden(current.ids, current.points, &current.sources, r);
      res.numLost += hidden;
      res.numRemoved += hidden;
    }
    const GeometryUpdate g = early.done ? std::move(early.update) : geometry.update(current, first, last);
    res.numDirectImages = g.numDirect;
    if (g.numDirect == 0) {
      res = stopStep(res, ControllerStatus::GeometryFailed,
                     "no path image has a consistent set of tracked points: stopped", numTracks());
      return false;
    }
    res.numGeometryOutliers = current.removeIf([&](std::size_t k) { return g.outlier[k] != 0; });
    res.numRemoved += res.numGeometryOutliers;
    return true;
  }

  /** With too few tracks left in the final stage, while the robot holds still: the points of the
   *  path images that the last geometry places in C_free, found again by guided matching (an
   *  occluder that hid them, and took the KLT's tracks with it, has moved on). True when enough
   *  are found. */
  bool reacquire(const cv::Mat &frame, TrackSet &current) {
    if (!focus.atDesired)
      return false;
    const int N = path.last();
    VisibilityChanges changes;
    visibility.addEntering(current, geometry, frame, N, N - 1, changes);
    return static_cast<int>(current.size()) >= params.minTracked;
  }

  /** Whether the first frame shows psi_0: at least min_tracked points of path image 0 in C_free
   *  are found there (guided matching at their own positions). False with res stopped
   *  (INITIAL_VIEW_MISMATCH) otherwise. Without the path image's grey image there is nothing to
   *  compare with and the frame is taken as it is. */
  bool showsInitialImage(const cv::Mat &frame, StepResult &res) {
    const PathImage &im0 = path.image(0);
    if (im0.grey.empty())
      return true;
    int candidates = 0, found = 0;
    for (Eigen::Index r = 0; r < im0.pixels.rows(); ++r) {
      const double u = im0.pixels(r, 0), v = im0.pixels(r, 1);
      if (!visibility.inFreeArea(u, v))
        continue;
      ++candidates;
      cv::Point2f p(static_cast<float>(u), static_cast<float>(v));
      if (refineByGuidedMatching(im0.grey, Eigen::Matrix3d::Identity(), Eigen::Vector2d(u, v), p, frame,
                                 kStartSearchRadiusPx, kStartMinScore))
        ++found;
    }
    if (found >= params.minTracked)
      return true;
    std::ostringstream os;
    os << "the first frame does not show the initial path image: " << found << " of its " << candidates
       << " points found where it has them (minimum " << params.minTracked << "): stopped";
    res = stopStep(res, ControllerStatus::InitialViewMismatch, os.str(), 0);
    return false;
  }

  /** Whether the tracks of the desired image are re-measured against it (the final stage). */
  bool remeasuresDesired() const { return focus.atDesired && geometry.known(path.last()); }

  /** The view geometry estimated alongside the tracker's photometric check, from the tracks before
   *  it: the frame's own when the check drops none (else it is undone). */
  struct EarlyEstimate {
    std::unique_ptr<ViewGeometry::State> before; // the geometry before the estimate
    GeometryUpdate update;
    bool done = false;
  };

  /** KLT from the last frame, with the tracks' sources, and the injected noise. Without noise, the
   *  desired image's tracks re-measured (final stage) and the view geometry of the images
   *  \p first ... \p last estimated (into \p early) alongside the tracker's photometric check, on
   *  the tracks before it: the same work as after it, which only drops tracks; in the potential
   *  stage, the view to the last step's reference image too (prepared, for the law to ask). */
  void trackPoints(const cv::Mat &frame, TrackSet &current, int first, int last, EarlyEstimate &early) {
    auto findSources = [&](TrackSet &t) { sourcesFrom(tracks, t); };
    const bool noisy = params.trackingNoisePx > 0.0;
    const bool remeasure = remeasuresDesired() && !noisy;
    std::unique_ptr<ViewGeometry::State> before = noisy ? nullptr : geometry.save();
    TrackSet measured;     // the tracks before the check
    Remeasured remeasured; // the desired image's tracks searched against it, and not found
    FeatureTracker::Alongside alongside = [&](const std::vector<long> &ids,
                                              const std::vector<cv::Point2f> &points) {
      keepFrame(frame);
      if (remeasure || before) {
        measured.ids = ids;
        measured.points = points;
        findSources(measured);
        if (remeasure)
          remeasured = visibility.remeasure(path.last(), measured, geometry, frame);
        if (before) {
          early.update = geometry.update(measured, first, last);
          early.done = true;
          if (law->asksFocusView() && early.update.numDirect > 0)
            geometry.prepareView(focus.focus); // the reference image of the last step's law
        }
      }
    };
    tracker.track(lastImage, tracks.points, tracks.ids, frame, current.ids, current.points, alongside);
    // the check's survivors that the re-measurement did not find, when they are many (no sources
    // yet: they are found below)
    Visibility::dropHidden(current.ids, current.points, nullptr, remeasured);
    if (early.done && current.size() == measured.size()) { // none dropped: the frame's tracks
      current = std::move(measured);
      early.before = std::move(before);
      return;
    }
    if (early.done) { // estimated on tracks the check dropped some of
      geometry.restore(*before);
      early.done = false;
    }
    for (std::size_t k = 0, j = 0; remeasure && k < current.size(); ++k, ++j) {
      while (measured.ids[j] != current.ids[k]) // the survivors, in order among them
        ++j;
      current.points[k] = measured.points[j];
    }
    if (noisy) {
      std::normal_distribution<float> g(0.0f, static_cast<float>(params.trackingNoisePx));
      for (cv::Point2f &q : current.points) {
        q.x += g(noise);
        q.y += g(noise);
      }
    }
    findSources(current);
  }

  /** The caller's frame copied for the next step, once. */
  void keepFrame(const cv::Mat &frame) {
    if (!frameKept)
      frame.copyTo(frameBuffers[nextBuffer]);
    frameKept = true;
  }

  /** 3. Tracks leaving C_free removed, reprojections entering it added; then V_i. */
  void updateVisibility(const cv::Mat &frame, TrackSet &current, StepResult &res) {
    const int N = path.last();
    const int towards = std::min(N, std::max(focus.focus, 0)),
              behind = std::min(N, std::max(focus.behind, 0));
    VisibilityChanges changes;
    changes.left = visibility.removeLeaving(current, behind);
    visibility.addEntering(current, geometry, frame, towards, behind, changes);
    initialized = true;
    keepFrame(frame);
    lastImage = frameBuffers[nextBuffer];
    nextBuffer ^= 1;
    frameKept = false;
    tracks = std::move(current);
    res.numLeft = changes.left;
    res.numAdded = changes.added;
    res.numRejected = changes.rejected;
    res.numRemoved += changes.left;
    res.numTracked = numTracks();
    visibility.measure(tracks, visible);
    res.visiblePerImage = visible.perImage;
  }
};

Controller::Controller(ImagePathData path, ControllerParams params)
    : m_path(std::move(path))
    , m_params(params) {
  m_params.validate();
  const CameraIntrinsics &cam = m_path.camera();
  if (m_params.kltWindow > std::min(cam.width, cam.height)) {
    std::ostringstream os;
    os << "klt_window: " << m_params.kltWindow << " px is larger than the camera's " << cam.width << "x"
       << cam.height << " images";
    throw InvalidInput(os.str());
  }
  m_potential =
      VisibilityPotential::freeArea(cam.width, cam.height, m_params.freeMarginPx, m_params.k, m_params.t);
  reset();
}

Controller::~Controller() = default;

void Controller::reset() {
  std::lock_guard<std::mutex> lock(m_mutex);
  m_impl = std::make_unique<Impl>(m_path, m_params, m_potential, m_robot ? &*m_robot : nullptr);
}

void Controller::setRobotJacobian(const Eigen::Matrix<double, 6, 6> &cVe, const Eigen::MatrixXd &eJe,
                                  const Eigen::VectorXd &qdotMax, RobotKind kind) {
  if (m_params.method != Method::Proposed)
    throw InvalidInput("robot Jacobian: only the proposed method solves its laws on the robot's velocities");
  RobotJacobian robot(cVe, eJe, qdotMax, kind); // checked before anything changes
  std::lock_guard<std::mutex> lock(m_mutex);
  m_robot = std::move(robot);
  m_impl->law->setRobot(&*m_robot);
}

void Controller::clearRobotJacobian() {
  std::lock_guard<std::mutex> lock(m_mutex);
  m_robot.reset();
  m_impl->law->setRobot(nullptr);
}

std::vector<TrackedPoint> Controller::trackedPoints() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  const TrackSet &t = m_impl->tracks;
  std::vector<TrackedPoint> out;
  out.reserve(t.size());
  for (std::size_t i = 0; i < t.size(); ++i)
    out.push_back({t.ids[i], t.points[i].x, t.points[i].y, t.sources[i]});
  return out;
}

Points2 Controller::reprojected(int i) const {
  if (i < 0 || i >= m_path.numImages())
    throw InvalidInput("reprojected: image index out of range");
  std::lock_guard<std::mutex> lock(m_mutex);
  const Eigen::Index rows = m_path.image(i).pixels.rows();
  Points2 out(rows, 2);
  Eigen::Index n = 0;
  for (Eigen::Index r = 0; r < rows; ++r) {
    Eigen::Vector2d p;
    if (m_impl->geometry.predict(i, static_cast<int>(r), p))
      out.row(n++) = p.transpose();
  }
  out.conservativeResize(n, 2);
  return out;
}

bool Controller::isDirect(int i) const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_impl->geometry.isDirect(i);
}

std::optional<Eigen::Matrix3d> Controller::currentHomography(int i) const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_impl->geometry.collineation(i);
}

std::optional<Eigen::Matrix4d> Controller::currentPose(int i) const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_impl->geometry.pose(i);
}

StepResult Controller::step(const unsigned char *data, int width, int height, std::size_t rowStride) {
  std::lock_guard<std::mutex> lock(m_mutex);
  Impl &s = *m_impl;
  StepResult res;
  res.step = s.step++;
  if (m_robot) // a stopped step still reports qdot = 0 of the robot's k DOF
    res.robotVelocity = Eigen::VectorXd::Zero(m_robot->dof());
  const std::string fault = frameFault(data, width, height, rowStride, m_path.camera());
  if (!fault.empty())
    return stopStep(res, ControllerStatus::InvalidInput, fault, s.numTracks());
  if (s.convergence.converged())
    return stopStep(res, ControllerStatus::Converged, "", s.numTracks());
  if (s.progress.stalled)
    return stopStep(res, ControllerStatus::Stalled, "no progress: stopped (reset to start again)",
                    s.numTracks());
  const cv::Mat frame(height, width, CV_8UC1, const_cast<unsigned char *>(data), rowStride);
  s.frameKept = false;
  try {
    return s.stages(frame, res);
  } catch (const InvalidInput &e) {
    // the stages check what they compute from the frame's tracks; an estimate that fails a check
    // is this frame's geometry failing, never the caller's error
    return stopStep(res, ControllerStatus::GeometryFailed,
                    std::string("the view geometry of this frame failed: ") + e.what(), s.numTracks());
  }
}

} // namespace vmserv
