#include "vmserv/control/interaction.hpp"

#include <cmath>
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

} // namespace vmserv
