// Homography estimation and the geometry of collineations.
#include "bindings.hpp"
#include "convert.hpp"

#include "vmserv/geometry/collineation.hpp"
#include "vmserv/geometry/homography.hpp"
#include "vmserv/geometry/pose.hpp"

#include <pybind11/stl.h>

namespace vmserv::bind {

namespace {
PlanarMotion motionFrom(ArrayLike R, ArrayLike t, ArrayLike n) {
  PlanarMotion s;
  s.R = toFixed<3, 3>(R, "R");
  requireRotation(s.R, "R");
  s.tOverD = toFixed<3, 1>(t, "t_over_d");
  s.n = toFixed<3, 1>(n, "n");
  if (!(s.n.norm() > 0.0))
    throw InvalidInput("n: the plane normal must be non-zero");
  s.n.normalize();
  return s;
}
} // namespace

void bindGeometry(py::module_ &m) {
  py::class_<HomographyFit>(m, "HomographyFit", "Robust homography fit: p_a ~ G p_b (pixels).")
      .def_readonly("G", &HomographyFit::aGb, "(3, 3) pixel homography aGb, Frobenius norm 1.")
      .def_property_readonly(
          "inliers",
          [](const HomographyFit &f) {
            py::array_t<bool> a(static_cast<py::ssize_t>(f.inliers.size()));
            auto w = a.mutable_unchecked<1>();
            for (std::size_t i = 0; i < f.inliers.size(); ++i)
              w(i) = f.inliers[i];
            return a;
          },
          "(N,) bool: whether each correspondence is an inlier.")
      .def_readonly("num_inliers", &HomographyFit::numInliers, "Number of inliers.")
      .def_readonly("rms_error_px", &HomographyFit::rmsErrorPx, "RMS transfer error of the inliers [px].")
      .def_readonly("max_error_px", &HomographyFit::maxErrorPx,
                    "Largest transfer error of the inliers [px], at most the threshold.")
      .def_readonly("iterations", &HomographyFit::iterations, "RANSAC samples drawn.");

  m.def(
      "estimate_homography",
      [](ArrayLike pb, ArrayLike pa, double thr, int maxIt, double conf, int minIn, std::uint32_t seed) {
        RansacOptions o;
        o.thresholdPx = thr;
        o.maxIterations = maxIt;
        o.confidence = conf;
        o.minInliers = minIn;
        o.seed = seed;
        const Points2 b = toPoints2(pb, "points_b"), a = toPoints2(pa, "points_a");
        py::gil_scoped_release release;
        return estimateHomography(b, a, o);
      },
      py::arg("points_b"), py::arg("points_a"), py::arg("threshold_px") = 2.0,
      py::arg("max_iterations") = 2000, py::arg("confidence") = 0.999, py::arg("min_inliers") = 4,
      py::arg("seed") = 0,
      "Seeded RANSAC homography G with points_a ~ G points_b ((N, 2) pixels each), refit on the "
      "consensus. threshold_px > 0 [px], max_iterations >= 1, confidence in (0, 1). Returns a "
      "HomographyFit; raises ValueError for bad points or options, or without a consensus.");
  m.def(
      "homography_dlt",
      [](ArrayLike pb, ArrayLike pa) {
        return homographyDLT(toPoints2(pb, "points_b"), toPoints2(pa, "points_a"));
      },
      py::arg("points_b"), py::arg("points_a"),
      "Least-squares (3, 3) homography through all (N, 2) pixel correspondences, N >= 4 (ViSP's "
      "normalized DLT). Raises ValueError for bad points or a degenerate system.");
  m.def(
      "transfer_errors",
      [](ArrayLike G, ArrayLike pb, ArrayLike pa) {
        return transferErrors(toFixed<3, 3>(G, "G"), toPoints2(pb, "points_b"), toPoints2(pa, "points_a"));
      },
      py::arg("G"), py::arg("points_b"), py::arg("points_a"),
      "(N,) transfer errors |p_a - G p_b| [px] (infinite for points mapped to infinity).");
  m.def(
      "metric_from_pixel",
      [](ArrayLike G, const CameraIntrinsics &c) {
        return finiteResult(metricFromPixel(toFixed<3, 3>(G, "G"), c), "metric_from_pixel");
      },
      py::arg("G"), py::arg("camera"), "H = K^-1 G K: the (3, 3) metric collineation of a pixel homography.");
  m.def(
      "pixel_from_metric",
      [](ArrayLike H, const CameraIntrinsics &c) {
        return finiteResult(pixelFromMetric(toFixed<3, 3>(H, "H"), c), "pixel_from_metric");
      },
      py::arg("H"), py::arg("camera"), "G = K H K^-1: the (3, 3) pixel homography of a metric collineation.");
  m.def(
      "normalize_collineation",
      [](ArrayLike H) {
        return finiteResult(normalizeCollineation(toFixed<3, 3>(H, "H")), "normalize_collineation");
      },
      py::arg("H"),
      "H scaled to middle singular value 1 and positive determinant. Raises ValueError for a singular "
      "matrix.");
  m.def(
      "compose_chain",
      [](const py::sequence &chain) {
        return finiteResult(composeChain(toFixedList<3, 3>(chain, "chain")), "compose_chain");
      },
      py::arg("chain"),
      "iH_k = iH_{i+1} ... {k-1}H_k (eq. 2), normalized: the product of (3, 3) matrices in order.");
  m.def(
      "transfer_points",
      [](ArrayLike H, ArrayLike p) {
        return fromPoints2(
            finiteResult(transferPoints(toFixed<3, 3>(H, "H"), toPoints2(p, "points")), "transfer_points"));
      },
      py::arg("H"), py::arg("points"),
      "m_a ~ H m_b for (N, 2) points (metric or pixel, as H is). Raises ValueError for a point mapped "
      "to infinity.");

  py::class_<PlanarMotion>(m, "PlanarMotion",
                           "One solution of aHb = R + t_over_d n^T: rotation aRb, translation over plane "
                           "distance atb / d_b, unit plane normal n in frame b.")
      .def(py::init(&motionFrom), py::arg("R"), py::arg("t_over_d"), py::arg("n"),
           "From a rotation R (3, 3), t_over_d (3,) and a non-zero normal n (3,), normalized here. Raises "
           "ValueError naming a bad argument.")
      .def_readonly("R", &PlanarMotion::R, "(3, 3) rotation aRb.")
      .def_readonly("t_over_d", &PlanarMotion::tOverD, "(3,) atb / d_b.")
      .def_readonly("n", &PlanarMotion::n, "(3,) unit normal of the plane in frame b.")
      .def(
          "collineation",
          [](const PlanarMotion &s) { return finiteResult(collineationFromMotion(s), "collineation"); },
          "The (3, 3) metric collineation R + t_over_d n^T.");

  m.def(
      "decompose_collineation_all",
      [](ArrayLike H, ArrayLike pts) {
        Points2 p;
        if (!pts.is_none())
          p = toPoints2(pts, "points_b");
        return decomposeCollineationAll(toFixed<3, 3>(H, "H"), p);
      },
      py::arg("H"), py::arg("points_b") = py::none(),
      "All physically valid PlanarMotion of a (3, 3) metric collineation (ViSP's decomposition): those "
      "that reproduce H and put the metric points_b (N, 2) of image b (default: the image centre) in "
      "front of both cameras.");
  m.def(
      "decompose_collineation",
      [](ArrayLike H, ArrayLike normal, py::object previous, ArrayLike pts) {
        DecompositionPrior prior;
        if (!normal.is_none())
          prior.normal = toFixed<3, 1>(normal, "prior_normal");
        if (!previous.is_none()) {
          if (!py::isinstance<PlanarMotion>(previous))
            throw InvalidInput("previous: expected a PlanarMotion or None");
          prior.previous = previous.cast<PlanarMotion>();
        }
        if (!pts.is_none())
          prior.pointsB = toPoints2(pts, "points_b");
        return decomposeCollineation(toFixed<3, 3>(H, "H"), prior);
      },
      py::arg("H"), py::arg("prior_normal") = py::none(), py::arg("previous") = py::none(),
      py::arg("points_b") = py::none(),
      "The PlanarMotion of a (3, 3) metric collineation chosen by a prior normal (3,) in frame b, else "
      "the nearest to the previous solution, else ViSP's default normal. Raises ValueError when no "
      "solution is physically valid.");
  m.def(
      "depth_ratios",
      [](const PlanarMotion &s, ArrayLike p) {
        return finiteResult(depthRatios(s, toPoints2(p, "points_a")), "depth_ratios");
      },
      py::arg("motion"), py::arg("points_a"),
      "(N,) depth ratios rho_j = Z_a,j / d_b of eq. (1) for (N, 2) metric points of image a. Raises "
      "ValueError if a depth is not positive.");
  m.def(
      "partial_pose", [](const PlanarMotion &s) { return finiteResult(partialPose(s), "partial_pose"); },
      py::arg("motion"),
      "(6,) partial pose error X = [-t/d, -theta u(R)] of the current frame a toward the desired b: "
      "zero at the goal.");
  m.def(
      "theta_u",
      [](ArrayLike R) {
        const Eigen::Matrix3d M = toFixed<3, 3>(R, "R");
        requireRotation(M, "R");
        return thetaU(M);
      },
      py::arg("R"),
      "(3,) theta u of a (3, 3) rotation matrix [rad] (ViSP's vpThetaUVector). Raises ValueError for a "
      "matrix that is not a rotation (|R^T R - I| over 1e-6, or a reflection).");
}

} // namespace vmserv::bind
