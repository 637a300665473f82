// The visibility stage, the matching-set selection, the visibility-potential law and the final
// servo, through their real code, against the truth of a synthetic planar scene (ViSP's
// exponential map moves the simulated camera).
#include "synthetic_path.hpp"

#include "vmserv/control/convergence_filter.hpp"
#include "vmserv/control/final_servo.hpp"
#include "vmserv/control/guided_matching.hpp"
#include "vmserv/control/homography_view_geometry.hpp"
#include "vmserv/control/interaction.hpp"
#include "vmserv/control/matching_set_selection.hpp"
#include "vmserv/control/progress_monitor.hpp"
#include "vmserv/control/visibility.hpp"
#include "vmserv/control/visibility_potential_law.hpp"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <set>
#include <visp3/core/vpExponentialMap.h>

using namespace vmserv;

namespace {

test::SyntheticPath makePath() {
  return test::SyntheticPath(test::PlanarScene::random(3000, 1.5, 5), test::routeAlongX(5, 0.25));
}

// A 640 x 480 texture: uniform noise from rng, blurred by a Gaussian of sigma px.
cv::Mat blurredNoise(cv::RNG &rng, double sigma) {
  cv::Mat noise(480, 640, CV_32F), grey;
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), sigma);
  noise.convertTo(grey, CV_8U);
  return grey;
}

vpHomogeneousMatrix moved(const vpHomogeneousMatrix &wMc, const Vector6 &T, double dt) {
  vpColVector v(6);
  for (int i = 0; i < 6; ++i)
    v[i] = T(i);
  return wMc * vpExponentialMap::direct(v, dt);
}

} // namespace

TEST(Visibility, HysteresisAndCapacityRules) {
  const test::SyntheticPath sp = makePath();
  const VisibilityPotential free = VisibilityPotential::freeArea(640, 480, 20.0);
  VisibilityParams p;
  p.maxTracked = 8;
  const Visibility vis(sp.path, free, p);
  TrackSet t;
  t.add(sp.path.image(0).ids[0], {15.0f, 200.0f}, 0);  // outside C_free, within the hysteresis: kept
  t.add(sp.path.image(0).ids[1], {5.0f, 200.0f}, 0);   // beyond it: removed
  t.add(sp.path.image(0).ids[2], {300.0f, 470.0f}, 0); // beyond it at the bottom: removed
  EXPECT_EQ(vis.removeLeaving(t, 0), 2);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t.ids[0], sp.path.image(0).ids[0]);
  // nearly full (> 3/4 of 8): the points no image from `behind` on holds make room
  TrackSet full;
  int onlyInZero = 0;
  for (long id : sp.path.image(0).ids)
    if (full.size() < 7 && sp.path.lastImageOf(id) == 0) {
      full.add(id, {320.0f, 240.0f}, 0);
      ++onlyInZero;
    }
  ASSERT_EQ(onlyInZero, 7);
  EXPECT_EQ(vis.removeLeaving(full, 1), 7);
  TrackSet few = t;
  EXPECT_EQ(vis.removeLeaving(few, 1), 0); // not nearly full: kept
}

TEST(Visibility, ReprojectedPointsLandOnTheTruePixelAndRespectCapacity) {
  const test::SyntheticPath sp = makePath();
  const vpHomogeneousMatrix now = test::downPose(0.3, 0.01, 0.8, 0.03);
  HomographyViewGeometry geometry(sp.path, {});
  TrackSet t = sp.tracksAt(now, 1);
  geometry.update(t, 1, 1);
  const VisibilityPotential free = VisibilityPotential::freeArea(640, 480, 20.0);
  VisibilityParams p;
  p.refineRadius = 0; // no image to refine against
  p.maxTracked = 1000;
  const Visibility vis(sp.path, free, p);
  const std::size_t before = t.size();
  VisibilityChanges changes;
  vis.addEntering(t, geometry, cv::Mat(), 2, 0, changes);
  ASSERT_GT(changes.added, 0);
  const Points2 truth = test::project(sp.scene.cam, now, sp.scene.points);
  for (std::size_t k = before; k < t.size(); ++k) {
    EXPECT_TRUE(free.contains(t.points[k].x, t.points[k].y));
    EXPECT_NEAR(t.points[k].x, truth(t.ids[k], 0), 1e-2);
    EXPECT_NEAR(t.points[k].y, truth(t.ids[k], 1), 1e-2);
  }
  // the capacity bounds the additions
  TrackSet capped = sp.tracksAt(now, 1);
  p.maxTracked = static_cast<int>(capped.size()) + 3;
  VisibilityChanges c2;
  Visibility(sp.path, free, p).addEntering(capped, geometry, cv::Mat(), 2, 0, c2);
  EXPECT_EQ(c2.added, 3);
  EXPECT_EQ(static_cast<int>(capped.size()), p.maxTracked);
}

TEST(Visibility, GuidedRefinementFindsTheTruePixel) {
  // a textured path image, and the current frame: the same texture shifted by (3.4, -2.2) px
  cv::RNG rng(3);
  const cv::Mat path = blurredNoise(rng, 2.0);
  cv::Mat frame(480, 640, CV_8UC1);
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, 3.4, 0, 1, -2.2);
  cv::warpAffine(path, frame, shift, path.size(), cv::INTER_LINEAR);
  Eigen::Matrix3d G = Eigen::Matrix3d::Identity();
  G(0, 2) = 3.4;
  G(1, 2) = -2.2;
  Eigen::Matrix3d wrong = G; // an error of the warp in translation: the search recovers it
  wrong(0, 2) += 4.0;
  const Eigen::Vector2d m(300.0, 200.0);
  cv::Point2f p(static_cast<float>(m.x() + 3.4 + 4.0), static_cast<float>(m.y() - 2.2));
  ASSERT_TRUE(refineByGuidedMatching(path, wrong, m, p, frame, 8, 0.8));
  EXPECT_NEAR(p.x, m.x() + 3.4, 0.2);
  EXPECT_NEAR(p.y, m.y() - 2.2, 0.2);
  cv::Point2f off(5.0f, 5.0f); // the search window leaves the frame: refused
  EXPECT_FALSE(refineByGuidedMatching(path, G, Eigen::Vector2d(2, 2), off, frame, 8, 0.8));
}

// The same search through OpenCV (warpPerspective of the re-anchored patch, matchTemplate
// TM_CCOEFF_NORMED, the parabola through the peak): the independent reference of the guided matching.
bool refineWithOpenCv(const cv::Mat &path, const Eigen::Matrix3d &warp, const Eigen::Vector2d &m,
                      cv::Point2f &p, const cv::Mat &frame, int radius, double minScore) {
  const int half = 7, side = 15;
  const int cx = static_cast<int>(std::lround(p.x)), cy = static_cast<int>(std::lround(p.y));
  const int x0 = cx - half - radius, y0 = cy - half - radius, roi = side + 2 * radius;
  if (x0 < 0 || y0 < 0 || x0 + roi > frame.cols || y0 + roi > frame.rows)
    return false;
  const Eigen::Vector3d q = warp * Eigen::Vector3d(m.x(), m.y(), 1.0);
  Eigen::Matrix3d anchor = Eigen::Matrix3d::Identity(), shift = Eigen::Matrix3d::Identity();
  anchor(0, 2) = cx - q.x() / q.z();
  anchor(1, 2) = cy - q.y() / q.z();
  shift(0, 2) = cx - half;
  shift(1, 2) = cy - half;
  const Eigen::Matrix3d M = (anchor * warp).inverse() * shift;
  cv::Mat Mcv(3, 3, CV_64F), templ, score;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      Mcv.at<double>(r, c) = M(r, c);
  cv::warpPerspective(path, templ, Mcv, cv::Size(side, side), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                      cv::BORDER_CONSTANT, cv::Scalar(0));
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
  p = cv::Point2f(static_cast<float>(cx + at.x - radius) + dx, static_cast<float>(cy + at.y - radius) + dy);
  return true;
}

TEST(Visibility, GuidedRefinementAgreesWithOpenCvsWarpAndTemplateMatching) {
  cv::RNG rng(11);
  const cv::Mat path = blurredNoise(rng, 2.5);
  std::vector<double> apart, off;
  for (int trial = 0; trial < 60; ++trial) {
    // a perspective warp near the identity: rotation, scale, shear, a little projective part
    const double a = rng.uniform(-0.3, 0.3), s = rng.uniform(0.85, 1.2);
    Eigen::Matrix3d G;
    G << s * std::cos(a), -s * std::sin(a) + rng.uniform(-0.05, 0.05), rng.uniform(-20.0, 20.0),
        s * std::sin(a), s * std::cos(a), rng.uniform(-20.0, 20.0), rng.uniform(-2e-4, 2e-4),
        rng.uniform(-2e-4, 2e-4), 1.0;
    cv::Mat Gcv(3, 3, CV_64F), frame;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        Gcv.at<double>(r, c) = G(r, c);
    cv::warpPerspective(path, frame, Gcv, path.size(), cv::INTER_LINEAR);
    const Eigen::Vector2d m(rng.uniform(200.0, 440.0), rng.uniform(150.0, 330.0));
    const Eigen::Vector3d t = G * Eigen::Vector3d(m.x(), m.y(), 1.0);
    const cv::Point2f truth(static_cast<float>(t.x() / t.z()), static_cast<float>(t.y() / t.z()));
    const int radius = trial % 2 ? 3 : 8; // the final stage's and the reprojection's searches
    const double reach = radius - 1.5;    // the peak stays inside the window
    const cv::Point2f guess(truth.x + static_cast<float>(rng.uniform(-reach, reach)),
                            truth.y + static_cast<float>(rng.uniform(-reach, reach)));
    cv::Point2f ours = guess, theirs = guess;
    const bool okOurs = refineByGuidedMatching(path, G, m, ours, frame, radius, 0.8);
    const bool okTheirs = refineWithOpenCv(path, G, m, theirs, frame, radius, 0.8);
    EXPECT_EQ(okOurs, okTheirs) << "trial " << trial;
    if (!(okOurs && okTheirs))
      continue;
    apart.push_back(cv::norm(ours - theirs));
    off.push_back(cv::norm(ours - truth));
  }
  ASSERT_GE(apart.size(), 50u); // the warps are mild: nearly every point is found
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  // OpenCV samples the warp on a 1/32-pixel grid and scores in float: a few hundredths apart
  EXPECT_LT(median(apart), 0.03);
  EXPECT_LT(*std::max_element(apart.begin(), apart.end()), 0.25);
  EXPECT_LT(median(off), 0.15);
  EXPECT_LT(*std::max_element(off.begin(), off.end()), 0.35);
}

TEST(Visibility, GuidedRefinementSearchesAnyRadiusAndTemplatesAcrossThePathImagesBorder) {
  // every radius from 0 (one position) past two chunks of offsets scored together, and points whose
  // template reaches past the path image's border (those texels count as 0): the search agrees
  // with OpenCV's, and a search gives the same answer whatever radius the one before used
  cv::RNG rng(5);
  const cv::Mat path = blurredNoise(rng, 2.5);
  cv::Mat frame;
  Eigen::Matrix3d G;
  G << 1.02, 0.03, 40.3, -0.02, 0.99, 30.6, 1e-5, -2e-5, 1.0;
  cv::Mat Gcv(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      Gcv.at<double>(r, c) = G(r, c);
  cv::warpPerspective(path, frame, Gcv, path.size(), cv::INTER_LINEAR);
  const std::vector<Eigen::Vector2d> points = {{320.0, 240.0}, {3.0, 200.0}, {300.0, 2.5}, {-2.0, -3.0}};
  const int radii = 19; // 0 .. 18
  std::vector<cv::Point2f> first(radii * points.size());
  std::vector<char> found(radii * points.size(), 0);
  for (int pass = 0; pass < 2; ++pass)
    for (int i = 0; i < radii; ++i) {
      const int radius = pass == 0 ? i : radii - 1 - i; // the second pass in the other order
      for (std::size_t j = 0; j < points.size(); ++j) {
        const Eigen::Vector2d &m = points[j];
        const Eigen::Vector3d t = G * Eigen::Vector3d(m.x(), m.y(), 1.0);
        const cv::Point2f guess(static_cast<float>(t.x() / t.z() + 0.3),
                                static_cast<float>(t.y() / t.z() - 0.4));
        cv::Point2f ours = guess, theirs = guess;
        const bool ok = refineByGuidedMatching(path, G, m, ours, frame, radius, 0.5);
        const std::size_t k = radius * points.size() + j;
        if (pass == 0) {
          EXPECT_EQ(ok, refineWithOpenCv(path, G, m, theirs, frame, radius, 0.5)) << radius << " " << j;
          if (ok)
            EXPECT_LT(cv::norm(ours - theirs), 0.25) << radius << " " << j;
          first[k] = ours;
          found[k] = ok;
        } else {
          EXPECT_EQ(ok, found[k] != 0) << radius << " " << j;
          EXPECT_EQ(ours, first[k]) << radius << " " << j;
        }
      }
    }
  EXPECT_GE(std::count(found.begin(), found.end(), true), 40);
}

TEST(Visibility, MeasureCountsTheVisiblePointsOfEachPathImage) {
  const test::SyntheticPath sp = makePath();
  const VisibilityPotential free = VisibilityPotential::freeArea(640, 480, 20.0);
  const Visibility vis(sp.path, free, VisibilityParams{});
  // every third point of every path image tracked, half of them inside C_free
  TrackSet t;
  std::set<long> seen, inside;
  for (int i = 0; i < sp.path.numImages(); ++i)
    for (std::size_t r = 0; r < sp.path.image(i).ids.size(); r += 3) {
      const long id = sp.path.image(i).ids[r];
      if (!seen.insert(id).second)
        continue;
      const bool in = seen.size() % 2 == 0;
      t.add(id, in ? cv::Point2f(320.0f, 240.0f) : cv::Point2f(5.0f, 5.0f), i);
      if (in)
        inside.insert(id);
    }
  VisibleSet v;
  vis.measure(t, v);
  ASSERT_EQ(static_cast<int>(v.perImage.size()), sp.path.numImages());
  for (int i = 0; i < sp.path.numImages(); ++i) {
    int expected = 0; // card(V_i): the image's points that are tracked inside C_free
    for (long id : sp.path.image(i).ids)
      expected += inside.count(id) ? 1 : 0;
    EXPECT_EQ(v.perImage[i], expected) << "image " << i;
    EXPECT_EQ(v.count(sp.path.image(i).ids), expected) << "image " << i;
  }
  EXPECT_EQ(v.positionOf.size(), inside.size());
}

namespace {

// A view geometry that knows the true warp of one path image: the current frame is that image
// shifted by a known translation. Only what remeasure asks is answered.
class ShiftedImageGeometry : public ViewGeometry {
public:
  explicit ShiftedImageGeometry(Eigen::Matrix3d G)
      : m_G(std::move(G)) {}
  void reset() override {}
  void initializeAtStart() override {}
  GeometryUpdate update(const TrackSet &, int, int) override { return {}; }
  bool known(int) const override { return true; }
  bool isDirect(int) const override { return true; }
  bool predict(int, int, Eigen::Vector2d &) const override { return false; }
  std::optional<Eigen::Matrix3d> localWarp(int, int) const override { return m_G; }
  std::optional<ViewToImage> viewTo(int, std::string &) override { return std::nullopt; }
  Eigen::VectorXd depthRatios(int, const std::vector<long> &, const Points2 &) override { return {}; }
  std::optional<Eigen::Matrix3d> collineation(int) const override { return m_G; }

private:
  Eigen::Matrix3d m_G;
};

} // namespace

namespace {

// Two path images of the same n points spread over the image (ids firstId, firstId + 1, ...),
// the second with the grey image \p grey.
std::vector<PathImage> twoImagesOfPoints(int n, long firstId, const cv::Mat &grey) {
  std::vector<PathImage> images(2);
  for (PathImage &im : images) {
    im.pixels.resize(n, 2);
    im.ids.resize(n);
  }
  for (int k = 0; k < n; ++k) {
    const double u = 40.0 + 560.0 * ((k * 37) % n) / n, v = 40.0 + 400.0 * ((k * 53) % n) / n;
    for (PathImage &im : images) {
      im.pixels.row(k) << u, v;
      im.ids[k] = firstId + k;
    }
  }
  images[1].grey = grey;
  return images;
}

} // namespace

TEST(Visibility, RemeasureMovesEveryTrackOfTheImageOntoItsTruePixel) {
  // a textured path image with 120 points; the frame is the texture shifted by (2.6, -1.3) px
  cv::RNG rng(5);
  const cv::Mat grey = blurredNoise(rng, 2.0);
  cv::Mat frame;
  const double sx = 2.6, sy = -1.3;
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, sx, 0, 1, sy);
  cv::warpAffine(grey, frame, shift, grey.size(), cv::INTER_LINEAR);
  const int n = 120;
  std::vector<PathImage> images = twoImagesOfPoints(n, 1000, grey);
  const ImagePathData path(images, {Eigen::Matrix3d::Identity()}, test::PlanarScene{}.cam);
  const VisibilityPotential free = VisibilityPotential::freeArea(640, 480, 20.0);
  VisibilityParams p;
  p.refineRadius = 4;
  const Visibility vis(path, free, p);
  Eigen::Matrix3d G = Eigen::Matrix3d::Identity();
  G(0, 2) = sx;
  G(1, 2) = sy;
  const ShiftedImageGeometry geometry(G);
  // tracks off by up to 1.5 px (KLT drift); one track of a point no path image holds: left alone
  TrackSet t;
  for (int k = 0; k < n; ++k) {
    const float du = static_cast<float>(1.5 * std::cos(k)), dv = static_cast<float>(1.5 * std::sin(k));
    t.add(1000 + k,
          {static_cast<float>(images[1].pixels(k, 0) + sx) + du,
           static_cast<float>(images[1].pixels(k, 1) + sy) + dv},
          1);
  }
  t.add(7, {100.0f, 100.0f}, 1);
  vis.remeasure(1, t, geometry, frame);
  // from 1.5 px off to the true pixel, within the parabola's sub-pixel bias (a few tenths at most)
  std::vector<double> off;
  for (int k = 0; k < n; ++k) {
    off.push_back(std::hypot(t.points[k].x - (images[1].pixels(k, 0) + sx),
                             t.points[k].y - (images[1].pixels(k, 1) + sy)));
    EXPECT_LT(off.back(), 0.45) << "track " << k;
  }
  std::nth_element(off.begin(), off.begin() + n / 2, off.end());
  EXPECT_LT(off[n / 2], 0.2);
  EXPECT_EQ(t.points[n], cv::Point2f(100.0f, 100.0f));
  // the same tracks re-measured a few at a time (below the threshold of the parallel search)
  // land on the same pixels, to the bit
  TrackSet few;
  for (int k = 0; k < 5; ++k)
    few.add(1000 + k,
            {static_cast<float>(images[1].pixels(k, 0) + sx + 1.5 * std::cos(k)),
             static_cast<float>(images[1].pixels(k, 1) + sy + 1.5 * std::sin(k))},
            1);
  vis.remeasure(1, few, geometry, frame);
  for (int k = 0; k < 5; ++k)
    EXPECT_EQ(few.points[k], t.points[k]) << "track " << k;
}

TEST(Visibility, RemeasureDropsTheTracksAnOccluderHidesOnlyWhenItHidesMany) {
  // the path image's texture, seen shifted in the frame; a flat grey quad over columns >= x0
  cv::RNG rng(9);
  const cv::Mat grey = blurredNoise(rng, 2.0);
  const double sx = 1.4, sy = 0.8;
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, sx, 0, 1, sy);
  const int n = 100;
  std::vector<PathImage> images = twoImagesOfPoints(n, 500, grey);
  const ImagePathData path(images, {Eigen::Matrix3d::Identity()}, test::PlanarScene{}.cam);
  const Visibility vis(path, VisibilityPotential::freeArea(640, 480, 20.0), VisibilityParams{});
  Eigen::Matrix3d G = Eigen::Matrix3d::Identity();
  G(0, 2) = sx;
  G(1, 2) = sy;
  const ShiftedImageGeometry geometry(G);
  auto tracksAtTruth = [&] {
    TrackSet t;
    for (int k = 0; k < n; ++k)
      t.add(
          500 + k,
          {static_cast<float>(images[1].pixels(k, 0) + sx), static_cast<float>(images[1].pixels(k, 1) + sy)},
          1);
    return t;
  };
  for (const int x0 : {420, 610}) {
    cv::Mat frame;
    cv::warpAffine(grey, frame, shift, grey.size(), cv::INTER_LINEAR);
    frame.colRange(x0, frame.cols).setTo(90);
    // hidden: the point's true pixel is under the quad (half its 15 x 15 patch or more); clear:
    // its patch, searched 3 px around, does not reach the quad
    std::vector<long> hidden, clear;
    for (int k = 0; k < n; ++k) {
      const double u = images[1].pixels(k, 0) + sx;
      if (u >= x0)
        hidden.push_back(500 + k);
      else if (u + 7 + 3 + 1 < x0)
        clear.push_back(500 + k);
    }
    TrackSet t = tracksAtTruth();
    const Remeasured r = vis.remeasure(1, t, geometry, frame);
    EXPECT_EQ(r.searched.size(), static_cast<std::size_t>(n));
    EXPECT_EQ(t.size(), static_cast<std::size_t>(n)); // the re-measurement itself drops none
    const int removed = Visibility::dropHidden(t.ids, t.points, &t.sources, r);
    std::vector<long> dropped; // the ids no longer tracked
    for (int k = 0; k < n; ++k)
      if (std::find(t.ids.begin(), t.ids.end(), 500 + k) == t.ids.end())
        dropped.push_back(500 + k);
    EXPECT_EQ(static_cast<std::size_t>(removed), dropped.size());
    EXPECT_EQ(t.sources.size(), t.ids.size());
    const bool many = hidden.size() >= static_cast<std::size_t>(0.1 * n);
    SCOPED_TRACE(x0);
    if (!many) { // a few hidden points: the view's own change, nothing dropped
      EXPECT_TRUE(dropped.empty());
      EXPECT_EQ(t.size(), static_cast<std::size_t>(n));
      continue;
    }
    for (long id : hidden) // every point of the quad's area is dropped ...
      EXPECT_NE(std::find(dropped.begin(), dropped.end(), id), dropped.end()) << id;
    for (long id : clear) // ... and none clear of it
      EXPECT_EQ(std::find(dropped.begin(), dropped.end(), id), dropped.end()) << id;
    EXPECT_EQ(t.size() + dropped.size(), static_cast<std::size_t>(n));
    for (long id : dropped)
      EXPECT_EQ(std::find(t.ids.begin(), t.ids.end(), id), t.ids.end()) << id;
    EXPECT_TRUE(std::is_sorted(t.ids.begin(), t.ids.end())); // the survivors in their order
  }
}

TEST(MatchingSetSelection, IStarAndTheAttractedSetOnConstructedVisibility) {
  const test::SyntheticPath sp = makePath();
  const ImagePathData &path = sp.path;
  VisibleSet v;
  auto show = [&](int i, int count) {
    const std::vector<long> &M = path.matchingSet(i);
    for (int k = 0; k < count; ++k)
      v.positionOf[M[k]] = cv::Point2f(320.0f, 240.0f);
  };
  MatchingSetSelection sel(path, {ControlMode::Default, 6, 40});
  EXPECT_EQ(sel.iStar(v), -1);
  show(0, 6);
  show(1, 5);
  // M_1 shares points with M_0: count exactly
  const int i1 = v.count(path.matchingSet(1));
  EXPECT_EQ(sel.iStar(v), i1 >= 6 ? 1 : 0);
  v.positionOf.clear();
  show(2, 6);
  EXPECT_EQ(sel.iStar(v), v.count(path.matchingSet(3)) >= 6 ? 3 : 2);
  EXPECT_EQ(sel.attracted(2), 3);               // default: M_{i*+1}
  EXPECT_EQ(sel.attracted(3), path.last() - 1); // never beyond M_{N-1}
  MatchingSetSelection paper(path, {ControlMode::Paper, 6, 40});
  EXPECT_EQ(paper.attracted(2), 2);
  EXPECT_EQ(paper.attracted(-1), 0);
}

TEST(MatchingSetSelection, StallBreakerMovesTheAttractedSetOn) {
  const test::SyntheticPath sp = makePath();
  MatchingSetSelection sel(sp.path, {ControlMode::Default, 6, 3});
  EXPECT_EQ(sel.attracted(-1), 1);
  for (int k = 0; k < 4; ++k)
    sel.recordPotential(1, 10.0, false); // no decrease: 3 steps are allowed
  EXPECT_EQ(sel.attracted(-1), 1);
  sel.recordPotential(1, 10.0, false);
  EXPECT_EQ(sel.attracted(-1), 2);   // M_1 counts as reached: M_2 is attracted
  sel.recordPotential(2, 5.0, true); // all of M_2 visible: reached at once
  EXPECT_EQ(sel.attracted(-1), 3);
}

TEST(VisibilityPotentialLaw, TwistLowersThePotentialAndPredictsThePointMotion) {
  const test::SyntheticPath sp = makePath();
  const CameraIntrinsics &cam = sp.scene.cam;
  const VisibilityPotential free = VisibilityPotential::freeArea(640, 480, 20.0);
  const vpHomogeneousMatrix now = test::downPose(0.05, 0.03, 0.82, 0.04, 0.03, -0.02);
  HomographyViewGeometry geometry(sp.path, {});
  geometry.update(sp.tracksAt(now, 2, 30.0), 2, 2);
  const int a = 2, r = 3;
  const std::vector<long> &Ma = sp.path.matchingSet(a);
  for (ControlMode mode : {ControlMode::Default, ControlMode::Paper}) {
    PotentialLawParams lp;
    lp.mode = mode;
    const VisibilityPotentialLaw law(free, cam, lp);
    const AttractedFeatures f = law.features(Ma, r, sp.path, VisibleSet{}, geometry);
    ASSERT_EQ(f.ids.size(), Ma.size());
    // the features are the true positions of M_a's points in the current frame
    const Points2 truth = test::project(cam, now, sp.scene.points);
    for (std::size_t j = 0; j < f.ids.size(); ++j)
      EXPECT_LT((f.pixels.row(j) - truth.row(f.ids[j])).norm(), 1e-3);
    Eigen::VectorXd grad;
    const double V0 = law.potential(f.pixels, grad);
    ASSERT_GT(V0, 1.0); // M_a lies partly outside C_free
    std::string why;
    const std::optional<ViewToImage> view = geometry.viewTo(r, why);
    ASSERT_TRUE(view) << why;
    const Points2 metric = cam.toMetric(f.pixels);
    const Eigen::MatrixXd L =
        interactionMatrix(metric, geometry.depthRatios(r, f.ids, metric), lp.planeDistance);
    double cond = 0.0;
    Vector6 T = law.twist(L, grad, *view, cond);
    ASSERT_TRUE(T.allFinite());
    EXPECT_GT(cond, 0.0);
    saturateTwist(T, 0.1, 0.4);
    if (mode == ControlMode::Default)
      EXPECT_EQ(T(5), 0.0); // wz is not driven by the potential without potentialYaw
    const double dt = 0.04;
    const vpHomogeneousMatrix next = moved(now, T, dt);
    const Points2 after = test::project(cam, next, sp.scene.points);
    Points2 moved(f.ids.size(), 2);
    for (std::size_t j = 0; j < f.ids.size(); ++j)
      moved.row(j) = after.row(f.ids[j]);
    EXPECT_LT(free.evaluate(moved), V0) << (mode == ControlMode::Paper ? "paper" : "default");
    // the first-order prediction L T dt of the metric motion matches the true one
    const Eigen::VectorXd predicted = L * T * dt;
    const Points2 dm = cam.toMetric(moved) - metric;
    for (std::size_t j = 0; j < f.ids.size(); ++j) {
      EXPECT_NEAR(predicted(2 * j), dm(j, 0), 1e-5 + 0.05 * std::abs(dm(j, 0)));
      EXPECT_NEAR(predicted(2 * j + 1), dm(j, 1), 1e-5 + 0.05 * std::abs(dm(j, 1)));
    }
  }
}

TEST(FinalServo, ExponentialDecreaseToTheGoalAndItsConvergenceFilter) {
  const vpHomogeneousMatrix goal = test::downPose(0.2, 0.1, 0.8, 0.3);
  vpHomogeneousMatrix cam = test::downPose(0.26, 0.06, 0.84, 0.42, 0.05, -0.03);
  FinalServoParams p;
  FinalServo servo(p);
  ConvergenceFilter convergence;
  const double dt = 0.04;
  double previous = test::truePartialPose(cam, goal).norm();
  int steps = 0;
  for (; steps < 1000 && !convergence.converges(test::truePartialPose(cam, goal)); ++steps) {
    const Vector6 X = test::truePartialPose(cam, goal);
    cam = moved(cam, servo.twist(X), dt);
    const double now = test::truePartialPose(cam, goal).norm();
    if (X.norm() > 1e-6) // exponential decrease: ||X|| shrinks by about exp(-lambda dt)
      EXPECT_NEAR(now / X.norm(), std::exp(-p.gain * dt), 0.01) << "step " << steps;
    previous = now;
  }
  ASSERT_TRUE(convergence.converged());
  EXPECT_LT(steps, 1000);
  const vpHomogeneousMatrix err = goal.inverse() * cam;
  EXPECT_LT(err.getTranslationVector().frobeniusNorm(), 2e-3);
  // a single step below the thresholds is not convergence
  ConvergenceFilter fresh;
  EXPECT_FALSE(fresh.converges(Vector6::Zero()));
  EXPECT_FALSE(fresh.converges(Vector6::Constant(0.1)));
}

// The stall test counts seconds in steps of the control period: at dt = 1e-4 s, 150 steps
// without progress are 15 ms, not a stall; at the default 0.04 s they are 6 s, one.
TEST(ProgressMonitor, StallsAfterItsTimeNotAfterACountOfSteps) {
  const double stallTime = 6.0;
  ProgressMonitor fine, coarse;
  fine.record(0, 1.0, 1e-4, stallTime);
  coarse.record(0, 1.0, 0.04, stallTime);
  for (int k = 0; k < 150; ++k) {
    fine.record(0, 1.0, 1e-4, stallTime);
    coarse.record(0, 1.0, 0.04, stallTime);
  }
  EXPECT_FALSE(fine.stalled);
  EXPECT_FALSE(coarse.stalled); // exactly 6 s: not more than the stall time
  coarse.record(0, 1.0, 0.04, stallTime);
  EXPECT_TRUE(coarse.stalled);
  for (int k = 0; k < 59'850; ++k)
    fine.record(0, 1.0, 1e-4, stallTime);
  EXPECT_FALSE(fine.stalled);
  for (int k = 0; k < 2; ++k)
    fine.record(0, 1.0, 1e-4, stallTime);
  EXPECT_TRUE(fine.stalled);
  // progress (a relative decrease of 1e-3) starts the time again
  ProgressMonitor p;
  for (int k = 0; k < 1000; ++k)
    p.record(0, 1.0 - 2e-3 * k, 0.04, stallTime);
  EXPECT_FALSE(p.stalled);
}
