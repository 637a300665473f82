#include "vmserv/geometry/homography.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <utility>

#include <visp3/core/vpException.h>
#include <visp3/vision/vpHomography.h>

namespace vmserv {
namespace {

// Smallest singular value of the centred point cloud relative to the largest: 0 for collinear points.
double collinearity(const Points2 &p) {
  const Eigen::RowVector2d mean = p.colwise().mean();
  const Eigen::Matrix2d cov = (p.rowwise() - mean).transpose() * (p.rowwise() - mean);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov);
  const double lmax = es.eigenvalues()(1);
  if (lmax <= 0.0)
    return 0.0;
  return std::sqrt(std::max(0.0, es.eigenvalues()(0)) / lmax);
}

int distinctCount(const Points2 &p, double tol) {
  std::vector<std::pair<long long, long long>> cells(static_cast<std::size_t>(p.rows()));
  for (Eigen::Index i = 0; i < p.rows(); ++i)
    cells[i] = {std::llround(p(i, 0) / tol), std::llround(p(i, 1) / tol)};
  std::sort(cells.begin(), cells.end());
  return static_cast<int>(std::unique(cells.begin(), cells.end()) - cells.begin());
}

bool sampleDegenerate(const Points2 &p, const int idx[4]) {
  // Any three of the four points (nearly) collinear makes the minimal problem ill-posed.
  for (int a = 0; a < 4; ++a)
    for (int b = a + 1; b < 4; ++b)
      for (int c = b + 1; c < 4; ++c) {
        const Eigen::Vector2d u = p.row(idx[b]) - p.row(idx[a]);
        const Eigen::Vector2d v = p.row(idx[c]) - p.row(idx[a]);
        const double area2 = std::abs(u.x() * v.y() - u.y() * v.x());
        const double scale = std::max(u.squaredNorm(), v.squaredNorm());
        if (scale <= 0.0 || area2 < 1e-3 * scale)
          return true;
      }
  return false;
}

// The similarity taking the four points idx of p to their centroid at the origin and their mean
// distance from it to sqrt(2) (Hartley's normalization), with its inverse.
void normalizeFour(const Points2 &p, const int idx[4], Eigen::Matrix3d &T, Eigen::Matrix3d &Tinv) {
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (int k = 0; k < 4; ++k)
    c += p.row(idx[k]).transpose();
  c /= 4.0;
  double spread = 0.0;
  for (int k = 0; k < 4; ++k)
    spread += (p.row(idx[k]).transpose() - c).norm();
  const double s = std::sqrt(2.0) / std::max(spread / 4.0, 1e-300);
  T << s, 0.0, -s * c.x(), 0.0, s, -s * c.y(), 0.0, 0.0, 1.0;
  Tinv << 1.0 / s, 0.0, c.x(), 0.0, 1.0 / s, c.y(), 0.0, 0.0, 1.0;
}

// The homography through the four correspondences idx (a RANSAC hypothesis), ||G||_F = 1: the null
// vector of the 8 x 9 DLT system on normalized points, as the last column of the orthogonal factor
// of its transpose. Zero when the system has rank below 8. (The hypotheses only choose the
// consensus; the estimate returned is the DLT of that consensus.)
Eigen::Matrix3d fitFour(const Points2 &pb, const Points2 &pa, const int idx[4]) {
  Eigen::Matrix3d Tb, TbInv, Ta, TaInv;
  normalizeFour(pb, idx, Tb, TbInv);
  normalizeFour(pa, idx, Ta, TaInv);
  Eigen::Matrix<double, 9, 8> At; // the transpose of A, one column a row of A h = 0
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d b = Tb * Eigen::Vector3d(pb(idx[k], 0), pb(idx[k], 1), 1.0);
    const Eigen::Vector3d a = Ta * Eigen::Vector3d(pa(idx[k], 0), pa(idx[k], 1), 1.0);
    At.col(2 * k) << -b, Eigen::Vector3d::Zero(), a.x() * b;
    At.col(2 * k + 1) << Eigen::Vector3d::Zero(), -b, a.y() * b;
  }
  const Eigen::ColPivHouseholderQR<Eigen::Matrix<double, 9, 8>> qr(At);
  if (qr.rank() < 8)
    return Eigen::Matrix3d::Zero();
  const Eigen::Matrix<double, 9, 1> h = qr.householderQ() * Eigen::Matrix<double, 9, 1>::Unit(8);
  Eigen::Matrix3d Hn;
  Hn << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), h(8);
  const Eigen::Matrix3d G = TaInv * Hn * Tb;
  const double n = G.norm();
  if (!(n > 0.0) || !G.allFinite())
    return Eigen::Matrix3d::Zero();
  return G / n;
}

Eigen::Matrix3d fitDLT(const Points2 &pb, const Points2 &pa, const std::vector<int> &rows) {
  std::vector<double> xb, yb, xa, ya;
  xb.reserve(rows.size());
  yb.reserve(rows.size());
  xa.reserve(rows.size());
  ya.reserve(rows.size());
  for (int r : rows) {
    xb.push_back(pb(r, 0));
    yb.push_back(pb(r, 1));
    xa.push_back(pa(r, 0));
    ya.push_back(pa(r, 1));
  }
  vpHomography H;
  try {
    vpHomography::DLT(xb, yb, xa, ya, H, true);
  } catch (const vpException &) { // a rank-deficient system (ViSP's matrix exception)
    return Eigen::Matrix3d::Zero();
  }
  Eigen::Matrix3d G;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      G(i, j) = H[i][j];
  const double n = G.norm();
  if (!(n > 0.0) || !G.allFinite())
    return Eigen::Matrix3d::Zero();
  return G / n;
}

// Row i of points_b corresponds to row i of points_a: both sets have one row a correspondence.
void requireSameLength(const Points2 &pb, const Points2 &pa) {
  if (pb.rows() != pa.rows()) {
    std::ostringstream os;
    os << "correspondences: points_b has " << pb.rows() << " rows but points_a has " << pa.rows();
    throw InvalidInput(os.str());
  }
}

} // namespace

void checkCorrespondences(const Points2 &pb, const Points2 &pa, int minCount) {
  requireSameLength(pb, pa);
  if (pb.rows() < minCount) {
    std::ostringstream os;
    os << "correspondences: need at least " << minCount << ", got " << pb.rows();
    throw InvalidInput(os.str());
  }
  requireFinite(pb, "points_b");
  requireFinite(pa, "points_a");
  const char *named[2] = {"points_b", "points_a"};
  const Points2 *both[2] = {&pb, &pa};
  for (int s = 0; s < 2; ++s)
    if (both[s]->cwiseAbs().maxCoeff() > kMaxPointCoordinate) {
      std::ostringstream os;
      os << "correspondences: " << named[s] << " has a coordinate beyond " << kMaxPointCoordinate
         << " (a homography's normalization and transfer of such points overflow)";
      throw InvalidInput(os.str());
    }
  const char *names[2] = {"points_b", "points_a"};
  const Points2 *sets[2] = {&pb, &pa};
  for (int s = 0; s < 2; ++s) {
    const Points2 &p = *sets[s];
    const double extent = std::max(1e-12, (p.colwise().maxCoeff() - p.colwise().minCoeff()).maxCoeff());
    if (distinctCount(p, 1e-9 * std::max(1.0, extent)) < 4) {
      std::ostringstream os;
      os << "correspondences: " << names[s] << " has fewer than 4 distinct points (repeated points)";
      throw InvalidInput(os.str());
    }
    if (collinearity(p) < 1e-6) {
      std::ostringstream os;
      os << "correspondences: " << names[s] << " are all collinear (degenerate configuration)";
      throw InvalidInput(os.str());
    }
  }
}

Eigen::Matrix3d homographyDLT(const Points2 &pb, const Points2 &pa) {
  checkCorrespondences(pb, pa);
  std::vector<int> rows(pb.rows());
  for (int i = 0; i < static_cast<int>(rows.size()); ++i)
    rows[i] = i;
  const Eigen::Matrix3d G = fitDLT(pb, pa, rows);
  if (G.isZero())
    throw InvalidInput("homography: the DLT system is degenerate");
  return G;
}

Eigen::VectorXd transferErrors(const Eigen::Matrix3d &aGb, const Points2 &pb, const Points2 &pa) {
  requireSameLength(pb, pa);
  Eigen::VectorXd e(pb.rows());
  for (Eigen::Index i = 0; i < pb.rows(); ++i) {
    const Eigen::Vector3d q = aGb * Eigen::Vector3d(pb(i, 0), pb(i, 1), 1.0);
    // Mapped to infinity, or beyond what a double holds (an overflow would give inf - inf = NaN).
    const double err = std::hypot(q.x() / q.z() - pa(i, 0), q.y() / q.z() - pa(i, 1));
    e(i) = (std::abs(q.z()) < 1e-12 || !std::isfinite(err)) ? std::numeric_limits<double>::infinity() : err;
  }
  return e;
}

namespace {

void checkRansacOptions(const RansacOptions &opt) {
  if (!(opt.thresholdPx > 0.0) || !std::isfinite(opt.thresholdPx))
    throw InvalidInput("ransac options: threshold_px must be a positive finite number");
  if (opt.maxIterations < 1)
    throw InvalidInput("ransac options: max_iterations must be at least 1");
  if (!(opt.confidence > 0.0 && opt.confidence < 1.0))
    throw InvalidInput("ransac options: confidence must lie in (0, 1)");
}

// Four distinct indices drawn uniformly from 0 .. n - 1 (a repeat is drawn again).
void drawFour(std::mt19937 &rng, std::uniform_int_distribution<int> &pick, int idx[4]) {
  for (int k = 0; k < 4; ++k) {
    bool fresh;
    do {
      idx[k] = pick(rng);
      fresh = true;
      for (int j = 0; j < k; ++j)
        fresh = fresh && idx[j] != idx[k];
    } while (!fresh);
  }
}

// The MSAC cost (the truncated quadratic) of transfer errors \p e at squared threshold \p t2,
// with the indices of the errors within it.
double msacScore(const Eigen::VectorXd &e, double t2, std::vector<int> &in) {
  double score = 0.0;
  for (Eigen::Index i = 0; i < e.size(); ++i) {
    const double e2 = e(i) * e(i);
    if (e2 <= t2) {
      in.push_back(static_cast<int>(i));
      score += e2;
    } else {
      score += t2;
    }
  }
  return score;
}

// The number of samples after which an all-inlier sample has been drawn with the confidence asked,
// for a consensus of \p inliers of \p n found at \p iteration, bounded by maxIterations: one more
// than \p iteration when the consensus holds (nearly) every point, \p current when it holds none.
int samplesNeeded(std::size_t inliers, int n, int iteration, int current, const RansacOptions &opt) {
  const double w = static_cast<double>(inliers) / n;
  const double pOk = std::pow(w, 4);
  if (pOk >= 1.0 - 1e-12)
    return iteration + 1;
  if (pOk > 0.0) {
    // in double, bounded before the cast: with 4 inliers of 600 it is about 2.3e9 samples
    const double k = std::ceil(std::log(1.0 - opt.confidence) / std::log(1.0 - pOk));
    return k < opt.maxIterations ? static_cast<int>(k) : opt.maxIterations;
  }
  return current;
}

// RANSAC over minimal samples of four, scored by MSAC, the number of samples adapted to the best
// consensus so far. \return the best consensus; \p iterations the samples drawn.
std::vector<int> ransacConsensus(const Points2 &pb, const Points2 &pa, const RansacOptions &opt,
                                 int &iterations) {
  const int n = static_cast<int>(pb.rows());
  std::mt19937 rng(opt.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  std::vector<int> best;
  double bestScore = std::numeric_limits<double>::infinity();
  int needed = opt.maxIterations;
  const double t2 = opt.thresholdPx * opt.thresholdPx;
  for (iterations = 0; iterations < needed && iterations < opt.maxIterations; ++iterations) {
    int idx[4];
    drawFour(rng, pick, idx);
    if (sampleDegenerate(pb, idx) || sampleDegenerate(pa, idx))
      continue;
    const Eigen::Matrix3d G = fitFour(pb, pa, idx);
    if (G.isZero())
      continue;
    std::vector<int> in;
    const double score = msacScore(transferErrors(G, pb, pa), t2, in);
    if (score < bestScore) {
      bestScore = score;
      best = std::move(in);
      needed = samplesNeeded(best.size(), n, iterations, needed, opt);
    }
  }
  return best;
}

// The DLT refitted on the consensus until the inlier set no longer changes (at most ten rounds);
// \p in the last set fitted.
Eigen::Matrix3d refitOnConsensus(const Points2 &pb, const Points2 &pa, double thresholdPx,
                                 std::vector<int> &in) {
  const int n = static_cast<int>(pb.rows());
  Eigen::Matrix3d G = fitDLT(pb, pa, in);
  for (int round = 0; round < 10 && !G.isZero(); ++round) {
    const Eigen::VectorXd e = transferErrors(G, pb, pa);
    std::vector<int> next;
    for (int i = 0; i < n; ++i)
      if (e(i) <= thresholdPx)
        next.push_back(i);
    if (next == in)
      break;
    if (static_cast<int>(next.size()) < 4)
      break;
    in = std::move(next);
    G = fitDLT(pb, pa, in);
  }
  return G;
}

// The fit reported for model G: its inliers are exactly the correspondences within the threshold.
HomographyFit reportFit(const Eigen::Matrix3d &G, const Points2 &pb, const Points2 &pa, double thresholdPx) {
  const int n = static_cast<int>(pb.rows());
  const Eigen::VectorXd e = transferErrors(G, pb, pa);
  HomographyFit fit;
  fit.aGb = G;
  fit.inliers.assign(n, false);
  double sum2 = 0.0;
  for (int i = 0; i < n; ++i) {
    if (e(i) <= thresholdPx) {
      fit.inliers[i] = true;
      ++fit.numInliers;
      sum2 += e(i) * e(i);
      fit.maxErrorPx = std::max(fit.maxErrorPx, e(i));
    }
  }
  fit.rmsErrorPx = fit.numInliers > 0 ? std::sqrt(sum2 / fit.numInliers) : 0.0;
  return fit;
}

} // namespace

HomographyFit estimateHomography(const Points2 &pb, const Points2 &pa, const RansacOptions &opt) {
  checkRansacOptions(opt);
  const int minInliers = std::max(4, opt.minInliers);
  checkCorrespondences(pb, pa, minInliers);
  const int n = static_cast<int>(pb.rows());
  int iterations = 0;
  std::vector<int> in = ransacConsensus(pb, pa, opt, iterations);
  if (static_cast<int>(in.size()) < minInliers) {
    std::ostringstream os;
    os << "homography: no consensus, only " << in.size() << " of " << n << " correspondences agree within "
       << opt.thresholdPx << " px";
    throw InvalidInput(os.str());
  }
  const Eigen::Matrix3d G = refitOnConsensus(pb, pa, opt.thresholdPx, in);
  if (G.isZero() || static_cast<int>(in.size()) < minInliers) {
    std::ostringstream os;
    os << "homography: no consensus after refinement (" << in.size() << " of " << n << " inliers)";
    throw InvalidInput(os.str());
  }
  HomographyFit fit = reportFit(G, pb, pa, opt.thresholdPx);
  if (fit.numInliers < minInliers) {
    std::ostringstream os;
    os << "homography: no consensus, only " << fit.numInliers << " of " << n
       << " correspondences within the threshold of the refined model";
    throw InvalidInput(os.str());
  }
  fit.iterations = iterations;
  return fit;
}

} // namespace vmserv
