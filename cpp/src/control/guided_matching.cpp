#include "vmserv/control/guided_matching.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace vmserv {

namespace {

// Bilinear sample of a grey image at (u, v); texels outside the image count as 0.
double sampleBilinear(const cv::Mat &image, double u, double v) {
  const double fu = std::floor(u), fv = std::floor(v);
  const int u0 = static_cast<int>(fu), v0 = static_cast<int>(fv);
  const double a = u - fu, b = v - fv;
  auto texel = [&](int x, int y) -> double {
    return (x < 0 || y < 0 || x >= image.cols || y >= image.rows) ? 0.0 : image.at<unsigned char>(y, x);
  };
  return (1.0 - b) * ((1.0 - a) * texel(u0, v0) + a * texel(u0 + 1, v0)) +
         b * ((1.0 - a) * texel(u0, v0 + 1) + a * texel(u0 + 1, v0 + 1));
}

// Buffers of the search, kept between calls (one set a thread) so that a call allocates nothing.
std::vector<double> &scoreBuffer(int size) {
  thread_local std::vector<double> buffer;
  if (static_cast<int>(buffer.size()) < size)
    buffer.resize(size);
  return buffer;
}

Eigen::MatrixXd &squareBuffer(Eigen::MatrixXd &buffer, int side) {
  if (buffer.rows() != side)
    buffer.setZero(side, side); // an integral image's first row and column stay 0
  return buffer;
}

Eigen::MatrixXd &windowBuffer(int side) {
  thread_local Eigen::MatrixXd buffer;
  return squareBuffer(buffer, side);
}

Eigen::MatrixXd &integralBuffer(int side) {
  thread_local Eigen::MatrixXd buffer;
  return squareBuffer(buffer, side);
}

Eigen::MatrixXd &integral2Buffer(int side) {
  thread_local Eigen::MatrixXd buffer;
  return squareBuffer(buffer, side);
}

} // namespace

bool refineByGuidedMatching(const cv::Mat &pathGrey, const Eigen::Matrix3d &warp, const Eigen::Vector2d &m,
                            cv::Point2f &p, const cv::Mat &frame, int radius, double minScore) {
  constexpr int half = 7, side = 2 * half + 1;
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
  // The template: the path image sampled bilinearly through M (pixels outside it are 0), as
  // warpPerspective(WARP_INVERSE_MAP, INTER_LINEAR) would; the score: zero-mean NCC at every
  // offset of the search window, as matchTemplate(TM_CCOEFF_NORMED). Both written here on fixed-size
  // buffers: through OpenCV, the per-call set-up of these 15 x 15 problems cost several times the
  // arithmetic (measured: the final stage re-measures every tracked point of the desired image
  // each step).
  constexpr int n = side * side;
  Eigen::Matrix<double, side, side> templ; // (x, y): column-major, as the window below
  for (int y = 0; y < side; ++y)
    for (int x = 0; x < side; ++x) {
      const Eigen::Vector3d s = M * Eigen::Vector3d(x, y, 1.0);
      templ(x, y) = s.z() > 1e-12 ? sampleBilinear(pathGrey, s.x() / s.z(), s.y() / s.z()) : 0.0;
    }
  const double mean = templ.mean();
  templ.array() -= mean;
  const double normT = templ.squaredNorm();
  if (!(normT >= 4.0 * n)) // standard deviation under 2 grey levels: a flat patch
    return false;
  // The search window as doubles, (x, y), with the integral images of I and I^2 for the window
  // sums; the cross term sum(T' I) is a fixed-size product that Eigen vectorizes.
  Eigen::MatrixXd &window = windowBuffer(roi);
  Eigen::MatrixXd &integral = integralBuffer(roi + 1), &integral2 = integral2Buffer(roi + 1);
  for (int y = 0; y < roi; ++y) {
    const unsigned char *row = frame.ptr<unsigned char>(y0 + y) + x0;
    double line = 0.0, line2 = 0.0;
    for (int x = 0; x < roi; ++x) {
      const double v = row[x];
      window(x, y) = v;
      line += v;
      line2 += v * v;
      integral(x + 1, y + 1) = integral(x + 1, y) + line;
      integral2(x + 1, y + 1) = integral2(x + 1, y) + line2;
    }
  }
  auto boxSum = [&](const Eigen::MatrixXd &S, int x, int y) {
    return S(x + side, y + side) - S(x, y + side) - S(x + side, y) + S(x, y);
  };
  const int positions = 2 * radius + 1;
  std::vector<double> &score = scoreBuffer(positions * positions);
  double best = -2.0;
  int atX = 0, atY = 0;
  for (int oy = 0; oy < positions; ++oy)
    for (int ox = 0; ox < positions; ++ox) {
      const double cross = templ.cwiseProduct(window.block<side, side>(ox, oy)).sum();
      const double sumI = boxSum(integral, ox, oy), sumI2 = boxSum(integral2, ox, oy);
      const double varI = sumI2 - sumI * sumI / n;
      const double ncc = varI > 1e-9 * n ? cross / std::sqrt(normT * varI) : 0.0;
      score[oy * positions + ox] = ncc;
      if (ncc > best) {
        best = ncc;
        atX = ox;
        atY = oy;
      }
    }
  if (!(best >= minScore))
    return false;
  auto peak = [](double a, double b, double c) {
    const double den = a - 2.0 * b + c;
    return std::abs(den) > 1e-6 ? std::clamp(0.5 * (a - c) / den, -0.5, 0.5) : 0.0;
  };
  auto at = [&](int x, int y) { return score[y * positions + x]; };
  double dx = 0.0, dy = 0.0;
  if (atX > 0 && atX < positions - 1)
    dx = peak(at(atX - 1, atY), at(atX, atY), at(atX + 1, atY));
  if (atY > 0 && atY < positions - 1)
    dy = peak(at(atX, atY - 1), at(atX, atY), at(atX, atY + 1));
  p.x = static_cast<float>(cx + atX - radius + dx);
  p.y = static_cast<float>(cy + atY - radius + dy);
  return true;
}

} // namespace vmserv
