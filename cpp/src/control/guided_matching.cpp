#include "vmserv/control/guided_matching.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

namespace vmserv {

namespace {

constexpr int kHalf = 7, kSide = 2 * kHalf + 1; // the template: kSide x kSide pixels
constexpr int kPaired = kSide - 1;              // its rows x = 0 .. kSide - 2 go in pairs
constexpr int kChunk = 8;                       // search offsets scored together

// Bilinear sample of a grey image at (u, v); texels outside the image count as 0.
double sampleBilinear(const cv::Mat &image, double u, double v) {
  const double fu = std::floor(u), fv = std::floor(v);
  const int u0 = static_cast<int>(fu), v0 = static_cast<int>(fv);
  const double a = u - fu, b = v - fv;
  double t00, t10, t01, t11;
  if (u0 >= 0 && v0 >= 0 && u0 + 1 < image.cols && v0 + 1 < image.rows) { // the four texels inside
    const unsigned char *row = image.ptr<unsigned char>(v0) + u0;
    const unsigned char *next = row + image.step[0];
    t00 = row[0];
    t10 = row[1];
    t01 = next[0];
    t11 = next[1];
  } else {
    auto texel = [&](int x, int y) -> double {
      return (x < 0 || y < 0 || x >= image.cols || y >= image.rows) ? 0.0 : image.at<unsigned char>(y, x);
    };
    t00 = texel(u0, v0);
    t10 = texel(u0 + 1, v0);
    t01 = texel(u0, v0 + 1);
    t11 = texel(u0 + 1, v0 + 1);
  }
  return (1.0 - b) * ((1.0 - a) * t00 + a * t10) + b * ((1.0 - a) * t01 + a * t11);
}

// The cross terms out[k] = sum_{x, y} T(x, y) W(k + x, y), k = 0 .. kChunk - 1, of kChunk adjacent
// offsets of the search (T: the template, column-major (x, y); W: the window from the chunk's
// first offset on, column-major with column stride \p stride, kChunk - 1 readable values past
// each column's end). Each sum is one chain of additions in a fixed order: the products of the
// template's rows x = 0 .. kSide - 2 in two partial sums (even x, odd x) column after column,
// the two added, then the products of its last row column after column (the order of Eigen's
// two-lane packet sum of T.cwiseProduct(W.block(k, 0)), whose results these are to the bit). The
// chunk's chains are independent: side by side, none waits on another's additions.
void crossChunk(const double *T, const double *W, Eigen::Index stride, double *out) {
  // two offsets a vector: the chunk's 2 x kChunk chains in kChunk vectors (a vector's lanes are
  // two chains: its operations are those of the lanes, one by one)
  typedef double Pair __attribute__((vector_size(2 * sizeof(double))));
  constexpr int pairs = kChunk / 2;
  auto load = [](const double *at) {
    Pair v;
    std::memcpy(&v, at, sizeof v);
    return v;
  };
  Pair even[pairs], odd[pairs];
  for (int k = 0; k < pairs; ++k) {
    even[k] = T[0] * load(W + 2 * k);
    odd[k] = T[1] * load(W + 2 * k + 1);
  }
  for (int y = 0; y < kSide; ++y) {
    const double *t = T + y * kSide, *w = W + y * stride;
    for (int x = (y == 0 ? 2 : 0); x < kPaired; x += 2) {
      const double te = t[x], to = t[x + 1];
      for (int k = 0; k < pairs; ++k) {
        even[k] += te * load(w + x + 2 * k);
        odd[k] += to * load(w + x + 1 + 2 * k);
      }
    }
  }
  Pair sum[pairs];
  for (int k = 0; k < pairs; ++k)
    sum[k] = even[k] + odd[k];
  for (int y = 0; y < kSide; ++y) {
    const double last = T[y * kSide + kPaired], *w = W + y * stride + kPaired;
    for (int k = 0; k < pairs; ++k)
      sum[k] += last * load(w + 2 * k);
  }
  std::memcpy(out, sum, sizeof sum);
}

// The buffers of the search, kept between calls (one set a thread) so that a call allocates
// nothing: the window, column-major (x, y), kChunk - 1 zeros past each column for the last chunk
// of offsets; the integral images of I and I^2 (first row and column 0); the scores.
struct SearchBuffers {
  int roi = -1;
  Eigen::MatrixXd window, integral, integral2;
  std::vector<double> score;

  void size(int side, int positions) {
    if (side != roi) {
      roi = side;
      window.setZero(side + kChunk - 1, side);
      integral.setZero(side + 1, side + 1);
      integral2.setZero(side + 1, side + 1);
    }
    const int chunks = (positions + kChunk - 1) / kChunk;
    if (static_cast<int>(score.size()) < positions * chunks * kChunk)
      score.resize(positions * chunks * kChunk);
  }
};

SearchBuffers &searchBuffers(int side, int positions) {
  thread_local SearchBuffers buffers;
  buffers.size(side, positions);
  return buffers;
}

// The map from a template pixel to a path image pixel: the template is centred on the current
// frame's pixel (cx, cy), onto which warp(m) is moved. False when warp(m) is at or behind infinity.
bool templateToPath(const Eigen::Matrix3d &warp, const Eigen::Vector2d &m, int cx, int cy,
                    Eigen::Matrix3d &M) {
  const Eigen::Vector3d q = warp * Eigen::Vector3d(m.x(), m.y(), 1.0);
  if (!(q.z() > 1e-12))
    return false;
  Eigen::Matrix3d anchor = Eigen::Matrix3d::Identity(); // moves warp(m) onto (cx, cy)
  anchor(0, 2) = cx - q.x() / q.z();
  anchor(1, 2) = cy - q.y() / q.z();
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity(); // template pixel -> current frame pixel
  shift(0, 2) = cx - kHalf;
  shift(1, 2) = cy - kHalf;
  M = (anchor * warp).inverse() * shift;
  return true;
}

using Template = Eigen::Matrix<double, kSide, kSide>; // (x, y): column-major, as the window

// The template: the path image sampled bilinearly through M (pixels outside it are 0), as
// warpPerspective(WARP_INVERSE_MAP, INTER_LINEAR) would. s = M (x, y, 1) a row at a time:
// s_i = (M_i0 x + M_i1 y) + M_i2, the positions first (the divisions side by side), then the samples.
void sampleTemplate(const cv::Mat &pathGrey, const Eigen::Matrix3d &M, Template &templ) {
  for (int y = 0; y < kSide; ++y) {
    const double ry0 = M(0, 1) * y, ry1 = M(1, 1) * y, ry2 = M(2, 1) * y;
    double u[kSide], v[kSide], w[kSide];
    for (int x = 0; x < kSide; ++x) {
      w[x] = (M(2, 0) * x + ry2) + M(2, 2);
      const double z = w[x] > 1e-12 ? w[x] : 1.0; // at or behind infinity: no sample
      u[x] = ((M(0, 0) * x + ry0) + M(0, 2)) / z;
      v[x] = ((M(1, 0) * x + ry1) + M(1, 2)) / z;
    }
    for (int x = 0; x < kSide; ++x)
      templ(x, y) = w[x] > 1e-12 ? sampleBilinear(pathGrey, u[x], v[x]) : 0.0;
  }
}

// The search window of the frame from (x0, y0) on, as doubles (x, y), with the integral images
// of I and I^2 for the window sums.
void fillWindow(const cv::Mat &frame, int x0, int y0, int roi, SearchBuffers &buffers) {
  Eigen::MatrixXd &window = buffers.window, &integral = buffers.integral, &integral2 = buffers.integral2;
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
}

struct Peak {
  double score = -2.0;
  int x = 0, y = 0;
};

// The zero-mean NCC of the (zero-mean) template at every offset of the search window, as
// matchTemplate(TM_CCOEFF_NORMED), left in buffers.score ((ox, oy) at oy * stride + ox); the
// cross terms sum(T' I) a chunk of offsets at a time. \return the best offset.
Peak scoreOffsets(const Template &templ, double normT, int positions, int stride, SearchBuffers &buffers) {
  constexpr int n = kSide * kSide;
  const Eigen::MatrixXd &window = buffers.window, &integral = buffers.integral,
                        &integral2 = buffers.integral2;
  auto boxSum = [&](const Eigen::MatrixXd &S, int x, int y) {
    return S(x + kSide, y + kSide) - S(x, y + kSide) - S(x + kSide, y) + S(x, y);
  };
  double *score = buffers.score.data();
  Peak best;
  for (int oy = 0; oy < positions; ++oy) {
    double *cross = score + oy * stride;
    for (int ox = 0; ox < positions; ox += kChunk)
      crossChunk(templ.data(), &window(ox, oy), window.outerStride(), cross + ox);
    for (int ox = 0; ox < positions; ++ox) {
      const double sumI = boxSum(integral, ox, oy), sumI2 = boxSum(integral2, ox, oy);
      const double varI = sumI2 - sumI * sumI / n;
      const double ncc = varI > 1e-9 * n ? cross[ox] / std::sqrt(normT * varI) : 0.0;
      cross[ox] = ncc;
      if (ncc > best.score) {
        best.score = ncc;
        best.x = ox;
        best.y = oy;
      }
    }
  }
  return best;
}

// The sub-pixel offset of the peak: a parabola through the scores beside it, on each axis.
Eigen::Vector2d subpixelOffset(const double *score, int stride, int positions, const Peak &best) {
  auto peak = [](double a, double b, double c) {
    const double den = a - 2.0 * b + c;
    return std::abs(den) > 1e-6 ? std::clamp(0.5 * (a - c) / den, -0.5, 0.5) : 0.0;
  };
  auto at = [&](int x, int y) { return score[y * stride + x]; };
  double dx = 0.0, dy = 0.0;
  if (best.x > 0 && best.x < positions - 1)
    dx = peak(at(best.x - 1, best.y), at(best.x, best.y), at(best.x + 1, best.y));
  if (best.y > 0 && best.y < positions - 1)
    dy = peak(at(best.x, best.y - 1), at(best.x, best.y), at(best.x, best.y + 1));
  return {dx, dy};
}

} // namespace

// The template and the NCC search are written here on fixed-size buffers: through OpenCV, the
// per-call set-up of these 15 x 15 problems cost several times the arithmetic (measured: the final
// stage re-measures every tracked point of the desired image each step).
bool refineByGuidedMatching(const cv::Mat &pathGrey, const Eigen::Matrix3d &warp, const Eigen::Vector2d &m,
                            cv::Point2f &p, const cv::Mat &frame, int radius, double minScore) {
  const int cx = static_cast<int>(std::lround(p.x)), cy = static_cast<int>(std::lround(p.y));
  const int x0 = cx - kHalf - radius, y0 = cy - kHalf - radius, roi = kSide + 2 * radius;
  if (x0 < 0 || y0 < 0 || x0 + roi > frame.cols || y0 + roi > frame.rows)
    return false;
  Eigen::Matrix3d M; // template pixel -> path image pixel
  if (!templateToPath(warp, m, cx, cy, M))
    return false;
  Template templ;
  sampleTemplate(pathGrey, M, templ);
  templ.array() -= templ.mean();
  const double normT = templ.squaredNorm();
  if (!(normT >= 4.0 * kSide * kSide)) // standard deviation under 2 grey levels: a flat patch
    return false;
  const int positions = 2 * radius + 1, stride = ((positions + kChunk - 1) / kChunk) * kChunk;
  SearchBuffers &buffers = searchBuffers(roi, positions);
  fillWindow(frame, x0, y0, roi, buffers);
  const Peak best = scoreOffsets(templ, normT, positions, stride, buffers);
  if (!(best.score >= minScore))
    return false;
  const Eigen::Vector2d d = subpixelOffset(buffers.score.data(), stride, positions, best);
  p.x = static_cast<float>(cx + best.x - radius + d.x());
  p.y = static_cast<float>(cy + best.y - radius + d.y());
  return true;
}

} // namespace vmserv
