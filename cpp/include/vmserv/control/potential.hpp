#pragma once
/** \file potential.hpp
 *  \brief The visibility potential of eq. (6) and its exact gradient, in pixels.
 *
 *  g(x) = x (atan(k pi x) / pi + t);  V_s(s_j) = g(u - u_M) + g(v - v_M) + g(u_m - u) + g(v_m - v).
 *  For t = 1/2 the potential vanishes (to within 1 / (k pi^2) a border) inside the free area and
 *  grows linearly, slope 1, outside it. The t terms of opposite borders cancel in the gradient.
 */
#include "vmserv/types.hpp"

namespace vmserv {

/** \brief The free area C_free = [uMin, uMax] x [vMin, vMax] (pixels) and the constants k, t. */
struct VisibilityPotential {
  double uMin = 0.0, uMax = 640.0, vMin = 0.0, vMax = 480.0;
  double k = 1.0; ///< sharpness (1/pixel)
  double t = 0.5; ///< offset; has no effect on the gradient

  /** \brief C_free of a width x height image shrunk by \p marginPx on every side. */
  static VisibilityPotential freeArea(int width, int height, double marginPx, double k = 1.0, double t = 0.5);

  /** \brief g(x). */
  double g(double x) const;
  /** \brief dg/dx = atan(k pi x)/pi + t + k x / (1 + (k pi x)^2). */
  double dg(double x) const;
  /** \brief V of one point (pixels). */
  double value(double u, double v) const;
  /** \brief Sum of V over the rows of \p pixels; the (N x 2) gradient dV/d(u, v) into \p grad if given. */
  double evaluate(const Points2 &pixels, Points2 *grad = nullptr) const;
  /** \brief Whether (u, v) lies in C_free. */
  bool contains(double u, double v) const { return u >= uMin && u <= uMax && v >= vMin && v <= vMax; }
};

} // namespace vmserv
