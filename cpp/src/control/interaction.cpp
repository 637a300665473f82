#include "vmserv/control/interaction.hpp"

#include <cmath>
#include <limits>
#include <sstream>

namespace vmserv {

Eigen::MatrixXd interactionMatrix(const Points2 &metric, const Eigen::VectorXd &rho, double d) {
  if (metric.rows() != rho.size()) {
    std::ostringstream os;
    os << "interaction matrix: " << metric.rows() << " points but " << rho.size() << " depth ratios";
    throw InvalidInput(os.str());
  }
  if (!(d > 0.0) || !std::isfinite(d))
    throw InvalidInput("interaction matrix: the plane distance d must be positive and finite");
  requireFinite(metric, "points");
  Eigen::MatrixXd L(2 * metric.rows(), 6);
  for (Eigen::Index j = 0; j < metric.rows(); ++j) {
    if (!(rho(j) > 0.0) || !std::isfinite(rho(j))) {
      std::ostringstream os;
      os << "interaction matrix: depth ratio " << j << " is not positive";
      throw InvalidInput(os.str());
    }
    const double x = metric(j, 0), y = metric(j, 1), iz = 1.0 / (rho(j) * d);
    L.row(2 * j) << -iz, 0.0, x * iz, x * y, -(1.0 + x * x), y;
    L.row(2 * j + 1) << 0.0, -iz, y * iz, 1.0 + y * y, -x * y, -x;
  }
  return L;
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

} // namespace vmserv
