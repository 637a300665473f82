#include "vmserv/control/guided_matching.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace vmserv {

bool refineByGuidedMatching(const cv::Mat &pathGrey, const Eigen::Matrix3d &warp, const Eigen::Vector2d &m,
                            cv::Point2f &p, const cv::Mat &frame, int radius, double minScore) {
  const int half = 7, side = 2 * half + 1;
  const int cx = static_cast<int>(std::lround(p.x)), cy = static_cast<int>(std::lround(p.y));
  const int x0 = cx - half - radius, y0 = cy - half - radius, roi = side + 2 * radius;
  if (x0 < 0 || y0 < 0 || x0 + roi > frame.cols || y0 + roi > frame.rows)
    return false;
  const Eigen::Vector3d q = warp * Eigen::Vector3d(m.x(), m.y(), 1.0);
  if (!(q.z() > 1e-12))
    return false;
  Eigen::Matrix3d anchor = Eigen::Matrix3d::Identity(); // moves warp(m) onto (cx, cy)
  anchor(0, 2) = cx - q.x() / q.z();
  anchor(1, 2) = cy - q.y() / q.z();
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity(); // template pixel -> current frame pixel
  shift(0, 2) = cx - half;
  shift(1, 2) = cy - half;
  const Eigen::Matrix3d M = (anchor * warp).inverse() * shift; // template pixel -> path image pixel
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

} // namespace vmserv
