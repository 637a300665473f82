#include "vmserv/control/potential.hpp"

#include <cmath>

namespace vmserv {

VisibilityPotential VisibilityPotential::freeArea(int width, int height, double marginPx, double k,
                                                  double t) {
  if (width <= 0 || height <= 0)
    throw InvalidInput("visibility potential: image size must be positive");
  if (!(marginPx >= 0.0) || 2.0 * marginPx >= std::min(width, height))
    throw InvalidInput("visibility potential: free-area margin must be >= 0 and leave a non-empty area");
  if (!(k > 0.0) || !std::isfinite(k) || !std::isfinite(t))
    throw InvalidInput("visibility potential: k must be positive and t finite");
  VisibilityPotential p;
  p.uMin = marginPx;
  p.vMin = marginPx;
  p.uMax = width - 1.0 - marginPx;
  p.vMax = height - 1.0 - marginPx;
  p.k = k;
  p.t = t;
  return p;
}

double VisibilityPotential::g(double x) const {
  return x * (std::atan(k * M_PI * x) / M_PI + t);
}

double VisibilityPotential::dg(double x) const {
  const double kpx = k * M_PI * x;
  return std::atan(kpx) / M_PI + t + k * x / (1.0 + kpx * kpx);
}

double VisibilityPotential::value(double u, double v) const {
  return g(u - uMax) + g(v - vMax) + g(uMin - u) + g(vMin - v);
}

double VisibilityPotential::evaluate(const Points2 &pixels, Points2 *grad) const {
  double sum = 0.0;
  if (grad)
    grad->resize(pixels.rows(), 2);
  for (Eigen::Index i = 0; i < pixels.rows(); ++i) {
    const double u = pixels(i, 0), v = pixels(i, 1);
    sum += value(u, v);
    if (grad) {
      (*grad)(i, 0) = dg(u - uMax) - dg(uMin - u);
      (*grad)(i, 1) = dg(v - vMax) - dg(vMin - v);
    }
  }
  return sum;
}

} // namespace vmserv
