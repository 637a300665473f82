#pragma once
/** \file types.hpp
 *  \brief Value types shared by the vmserv core: point arrays, twists, intrinsics, errors.
 */
#include <Eigen/Dense>
#include <stdexcept>
#include <string>

namespace vmserv {

/** \brief N x 2 array of 2D points, one row a point; pixel (u, v) or metric (x, y) as named. */
using Points2 = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;
/** \brief A camera twist [vx vy vz wx wy wz] (m/s, rad/s) or a 6-vector pose error. */
using Vector6 = Eigen::Matrix<double, 6, 1>;

/** \brief Thrown on bad input (shapes, non-finite values, degenerate data, no consensus).
 *  The bindings turn it into a Python ValueError; its message names the input and the fault. */
class InvalidInput : public std::invalid_argument {
public:
  using std::invalid_argument::invalid_argument;
};

/** \brief Pinhole intrinsics without distortion, pixels: u = px x + u0, v = py y + v0. */
struct CameraIntrinsics {
  /** \brief Focal lengths px, py lie in [kMinFocalPx, kMaxFocalPx] (pixels). */
  static constexpr double kMinFocalPx = 1e-3;
  static constexpr double kMaxFocalPx = 1e7;
  /** \brief |u0| and |v0| are at most this (pixels). */
  static constexpr double kMaxPrincipalPointPx = 1e7;
  /** \brief width x height is at most this: 100 megapixels, 100 MB a grey image. */
  static constexpr double kMaxImagePixels = 1e8;

  double px = 600.0;
  double py = 600.0;
  double u0 = 320.0;
  double v0 = 240.0;
  int width = 640;
  int height = 480;

  /** \brief Throws InvalidInput unless all values are finite, focal lengths in [kMinFocalPx,
   *  kMaxFocalPx], the principal point within kMaxPrincipalPointPx, the size positive and of at
   *  most kMaxImagePixels. */
  void validate() const;
  /** \brief K = [px 0 u0; 0 py v0; 0 0 1]. */
  Eigen::Matrix3d K() const;
  /** \brief K^-1. */
  Eigen::Matrix3d Kinv() const;
  /** \brief Pixel (u, v) to normalized metric (x, y), row by row. */
  Points2 toMetric(const Points2 &pixels) const;
  /** \brief Normalized metric (x, y) to pixel (u, v), row by row. */
  Points2 toPixels(const Points2 &metric) const;
};

/** \brief Throws InvalidInput naming \p name unless every entry of \p m is finite. */
void requireFinite(const Eigen::Ref<const Eigen::MatrixXd> &m, const std::string &name);

} // namespace vmserv
