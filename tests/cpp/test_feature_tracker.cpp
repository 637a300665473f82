// The tracker: KLT with the photometric check, and the work it runs alongside the check.
#include "vmserv/control/feature_tracker.hpp"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <atomic>

using namespace vmserv;

namespace {

struct TwoFrames {
  cv::Mat reference, current;
  std::vector<cv::Point2f> points;
  std::vector<long> ids;
};

// A textured frame and the same texture shifted by (2.3, -1.4) px, with two squares blanked in the
// second one: the tracks there fail the photometric check. Points on a grid, ids 100, 101, ...
TwoFrames makeFrames() {
  TwoFrames f;
  cv::RNG rng(8);
  cv::Mat noise(480, 640, CV_32F);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
  noise.convertTo(f.reference, CV_8U);
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, 2.3, 0, 1, -1.4);
  cv::warpAffine(f.reference, f.current, shift, f.reference.size(), cv::INTER_LINEAR);
  f.current(cv::Rect(100, 100, 60, 60)).setTo(128);
  f.current(cv::Rect(400, 300, 60, 60)).setTo(128);
  for (int y = 40; y < 440; y += 30)
    for (int x = 40; x < 600; x += 30) {
      f.points.emplace_back(static_cast<float>(x), static_cast<float>(y));
      f.ids.push_back(100 + static_cast<long>(f.ids.size()));
    }
  return f;
}

} // namespace

TEST(FeatureTracker, WorkAlongsideTheCheckSeesEveryTrackBeforeItAndChangesNothing) {
  const TwoFrames f = makeFrames();
  FeatureTracker plain, withWork;
  std::vector<long> ids, ids2;
  std::vector<cv::Point2f> pts, pts2;
  plain.track(f.reference, f.points, f.ids, f.current, ids, pts);
  std::vector<long> seenIds;
  std::vector<cv::Point2f> seenPts;
  std::atomic<int> calls{0};
  withWork.track(f.reference, f.points, f.ids, f.current, ids2, pts2,
                 [&](const std::vector<long> &i, const std::vector<cv::Point2f> &p) {
                   ++calls;
                   seenIds = i;
                   seenPts = p;
                 });
  EXPECT_EQ(calls.load(), 1);
  EXPECT_EQ(ids, ids2); // the check's result is the same with work alongside
  EXPECT_EQ(pts, pts2);
  // the tracks moved by the shift; those in the blanked squares dropped by the check
  ASSERT_GT(ids.size(), f.ids.size() / 2);
  EXPECT_LT(ids.size(), f.ids.size());
  const cv::Rect near1(100 - 25, 100 - 25, 110, 110), near2(400 - 25, 300 - 25, 110, 110);
  for (std::size_t k = 0; k < ids.size(); ++k) {
    const cv::Point2f &start = f.points[ids[k] - 100];
    if (near1.contains(start) || near2.contains(start))
      continue; // the KLT window reaches into a blanked square
    EXPECT_NEAR(pts[k].x - start.x, 2.3, 0.1);
    EXPECT_NEAR(pts[k].y - start.y, -1.4, 0.1);
  }
  // the work saw the tracks before the check: the survivors among them, in order, at their positions
  EXPECT_GT(seenIds.size(), ids.size());
  ASSERT_EQ(seenIds.size(), seenPts.size());
  std::size_t j = 0;
  for (std::size_t k = 0; k < ids.size(); ++k, ++j) {
    while (j < seenIds.size() && seenIds[j] != ids[k])
      ++j;
    ASSERT_LT(j, seenIds.size()) << "survivor " << ids[k] << " not among the tracks before the check";
    EXPECT_EQ(seenPts[j], pts[k]);
  }
}

TEST(FeatureTracker, NoPointsNoWork) {
  const TwoFrames f = makeFrames();
  FeatureTracker tracker;
  std::vector<long> ids;
  std::vector<cv::Point2f> pts;
  int calls = 0;
  tracker.track(f.reference, {}, {}, f.current, ids, pts,
                [&](const std::vector<long> &, const std::vector<cv::Point2f> &) { ++calls; });
  EXPECT_TRUE(ids.empty());
  EXPECT_EQ(calls, 0);
}
