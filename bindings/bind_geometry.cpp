#include "bindings.hpp"
#include "convert.hpp"

#include "vmserv/geometry/collineation.hpp"
#include "vmserv/geometry/homography.hpp"

#include <pybind11/stl.h>

namespace vmserv::bind {

namespace {
PlanarMotion motionFrom(py::handle R, py::handle t, py::handle n) {
  PlanarMotion s;
  s.R = toFixed<3, 3>(R, "R");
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
      .def_readonly("G", &HomographyFit::aGb, "3x3 pixel homography aGb, Frobenius norm 1")
      .def_property_readonly("inliers",
                             [](const HomographyFit &f) {
                               py::array_t<bool> a(static_cast<py::ssize_t>(f.inliers.size()));
                               auto w = a.mutable_unchecked<1>();
                               for (std::size_t i = 0; i < f.inliers.size(); ++i)
                                 w(i) = f.inliers[i];
                               return a;
                             })
      .def_readonly("num_inliers", &HomographyFit::numInliers)
      .def_readonly("rms_error_px", &HomographyFit::rmsErrorPx)
      .def_readonly("max_error_px", &HomographyFit::maxErrorPx)
      .def_readonly("iterations", &HomographyFit::iterations);

  m.def(
      "estimate_homography",
      [](py::handle pb, py::handle pa, double thr, int maxIt, double conf, int minIn, std::uint32_t seed) {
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
      py::arg("seed") = 0, "Seeded RANSAC homography G with points_a ~ G points_b (Nx2 pixels each).");
  m.def(
      "homography_dlt",
      [](py::handle pb, py::handle pa) {
        return homographyDLT(toPoints2(pb, "points_b"), toPoints2(pa, "points_a"));
      },
      py::arg("points_b"), py::arg("points_a"), "Least-squares homography through all correspondences.");
  m.def(
      "transfer_errors",
      [](py::handle G, py::handle pb, py::handle pa) {
        return transferErrors(toFixed<3, 3>(G, "G"), toPoints2(pb, "points_b"), toPoints2(pa, "points_a"));
      },
      py::arg("G"), py::arg("points_b"), py::arg("points_a"));
  m.def(
      "metric_from_pixel",
      [](py::handle G, const CameraIntrinsics &c) { return metricFromPixel(toFixed<3, 3>(G, "G"), c); },
      py::arg("G"), py::arg("camera"), "H = K^-1 G K");
  m.def(
      "pixel_from_metric",
      [](py::handle H, const CameraIntrinsics &c) { return pixelFromMetric(toFixed<3, 3>(H, "H"), c); },
      py::arg("H"), py::arg("camera"), "G = K H K^-1");
  m.def(
      "normalize_collineation", [](py::handle H) { return normalizeCollineation(toFixed<3, 3>(H, "H")); },
      py::arg("H"), "H scaled to middle singular value 1 and positive determinant");
  m.def(
      "compose_chain",
      [](const py::sequence &chain) {
        std::vector<Eigen::Matrix3d> v;
        for (std::size_t i = 0; i < chain.size(); ++i)
          v.push_back(toFixed<3, 3>(chain[i], "chain[" + std::to_string(i) + "]"));
        return composeChain(v);
      },
      py::arg("chain"), "iH_k = iH_{i+1} ... {k-1}H_k (eq. 2)");
  m.def(
      "transfer_points",
      [](py::handle H, py::handle p) {
        return fromPoints2(transferPoints(toFixed<3, 3>(H, "H"), toPoints2(p, "points")));
      },
      py::arg("H"), py::arg("points"), "m_a ~ H m_b for Nx2 points");

  py::class_<PlanarMotion>(m, "PlanarMotion", "aHb = R + t_over_d n^T (n: plane normal in frame b).")
      .def(py::init(&motionFrom), py::arg("R"), py::arg("t_over_d"), py::arg("n"))
      .def_readonly("R", &PlanarMotion::R)
      .def_readonly("t_over_d", &PlanarMotion::tOverD)
      .def_readonly("n", &PlanarMotion::n)
      .def("collineation", &collineationFromMotion);

  m.def(
      "decompose_collineation_all",
      [](py::handle H, py::handle pts) {
        Points2 p;
        if (!pts.is_none())
          p = toPoints2(pts, "points_b");
        return decomposeCollineationAll(toFixed<3, 3>(H, "H"), p);
      },
      py::arg("H"), py::arg("points_b") = py::none(),
      "All physically valid (R, t/d, n) of a metric collineation (ViSP).");
  m.def(
      "decompose_collineation",
      [](py::handle H, py::handle normal, py::object previous, py::handle pts) {
        DecompositionPrior prior;
        if (!normal.is_none())
          prior.normal = toFixed<3, 1>(normal, "prior_normal");
        if (!previous.is_none())
          prior.previous = previous.cast<PlanarMotion>();
        if (!pts.is_none())
          prior.pointsB = toPoints2(pts, "points_b");
        return decomposeCollineation(toFixed<3, 3>(H, "H"), prior);
      },
      py::arg("H"), py::arg("prior_normal") = py::none(), py::arg("previous") = py::none(),
      py::arg("points_b") = py::none(), "The solution chosen by a prior normal or the previous solution.");
  m.def(
      "depth_ratios",
      [](const PlanarMotion &s, py::handle p) { return depthRatios(s, toPoints2(p, "points_a")); },
      py::arg("motion"), py::arg("points_a"), "rho_j = Z_a,j / d_b of eq. (1), metric points of image a");
  m.def("partial_pose", &partialPose, py::arg("motion"), "X = [-t/d, -theta u(R)]: zero at the goal");
  m.def(
      "theta_u", [](py::handle R) { return thetaU(toFixed<3, 3>(R, "R")); }, py::arg("R"));
}

} // namespace vmserv::bind
