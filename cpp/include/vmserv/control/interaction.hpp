#pragma once
/** \file interaction.hpp
 *  \brief The interaction matrix of image points written with the depth ratios rho (Section III.B.5):
 *  L = [S / d, Q], rows 2j, 2j+1 for point j, where Z_j = rho_j d:
 *  S_j = [-1/rho 0 x/rho; 0 -1/rho y/rho], Q_j = [xy -(1+x^2) y; 1+y^2 -xy -x].
 *  (The paper prints (1/d)[S Q]; only S scales with 1/d.)
 */
#include "vmserv/types.hpp"

namespace vmserv {

/** \brief The 2N x 6 interaction matrix of N metric points (x, y) with depth ratios \p rho and the
 *  plane distance \p d (metres), so that d(x, y)/dt = L T for a camera twist T. Throws InvalidInput
 *  on non-positive rho or d. */
Eigen::MatrixXd interactionMatrix(const Points2 &metric, const Eigen::VectorXd &rho, double d);

/** \brief The SVD pseudo-inverse of the law's matrix \p A (singular values below 1e-9 of the largest
 *  are dropped); \p cond receives its condition number (infinite if singular). */
Eigen::MatrixXd pseudoInverse(const Eigen::MatrixXd &A, double &cond);

} // namespace vmserv
