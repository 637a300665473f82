#include "bindings.hpp"
#include "convert.hpp"
#include "convert_image.hpp"

#include "vmserv/control/controller.hpp"
#include "vmserv/control/feature_tracker.hpp"
#include "vmserv/control/interaction.hpp"
#include "vmserv/control/potential.hpp"

#include <pybind11/stl.h>

namespace vmserv::bind {

namespace {

ImagePathData pathFrom(const py::sequence &points, const py::sequence &ids, const py::sequence &Gs,
                       const CameraIntrinsics &cam, const py::object &greys) {
  if (points.size() != ids.size())
    throw InvalidInput("image path: points and point_ids differ in length");
  std::vector<PathImage> images;
  for (std::size_t i = 0; i < points.size(); ++i) {
    PathImage im;
    im.pixels = toPoints2(points[i], "image path: points[" + std::to_string(i) + "]");
    py::array a = asNumericArray(ids[i], "image path: point_ids[" + std::to_string(i) + "]");
    if (a.ndim() != 1)
      throw InvalidInput("image path: point_ids[" + std::to_string(i) + "] must be one-dimensional");
    auto d = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(a);
    for (py::ssize_t k = 0; k < d.shape(0); ++k)
      im.ids.push_back(static_cast<long>(d.data()[k]));
    images.push_back(std::move(im));
  }
  if (!greys.is_none()) {
    py::sequence gs = greys.cast<py::sequence>();
    if (gs.size() != 0 && gs.size() != images.size())
      throw InvalidInput("image path: images and points differ in length");
    for (std::size_t i = 0; i < gs.size(); ++i)
      images[i].grey = toGreyMat(gs[i], "image path: images[" + std::to_string(i) + "]");
  }
  std::vector<Eigen::Matrix3d> G;
  for (std::size_t i = 0; i < Gs.size(); ++i)
    G.push_back(toFixed<3, 3>(Gs[i], "image path: collineations[" + std::to_string(i) + "]"));
  return ImagePathData(std::move(images), std::move(G), cam);
}

py::dict resultDict(const StepResult &r) {
  py::dict d;
  d["twist"] = r.twist;
  d["status"] = statusName(r.status);
  d["message"] = r.message;
  d["step"] = r.step;
  d["i_star"] = r.iStar;
  d["attracted"] = r.attracted;
  d["num_tracked"] = r.numTracked;
  d["num_attracted"] = r.numAttracted;
  d["num_attracted_visible"] = r.numAttractedVisible;
  d["num_added"] = r.numAdded;
  d["num_removed"] = r.numRemoved;
  d["num_lost"] = r.numLost;
  d["num_outliers"] = r.numOutliers;
  d["num_left"] = r.numLeft;
  d["num_rejected"] = r.numRejected;
  d["num_direct"] = r.numDirect;
  d["potential"] = r.potential;
  d["error_norm"] = r.errorNorm;
  d["condition_number"] = r.conditionNumber;
  d["saturation"] = r.saturation;
  d["visible_per_image"] = r.visiblePerImage;
  return d;
}

} // namespace

void bindController(py::module_ &m) {
  py::enum_<Method>(m, "Method")
      .value("PROPOSED", Method::Proposed)
      .value("INTERPOLATION", Method::Interpolation)
      .value("SWITCHING", Method::Switching);
  py::enum_<ControlMode>(m, "ControlMode")
      .value("PAPER", ControlMode::Paper)
      .value("DEFAULT", ControlMode::Default);

  py::class_<ControllerParams> p(m, "ControllerParams", "Parameters of the controller (see controller.hpp).");
  p.def(py::init<>());
#define VMSERV_FIELD(py_name, member) p.def_readwrite(py_name, &ControllerParams::member)
  VMSERV_FIELD("method", method);
  VMSERV_FIELD("mode", mode);
  VMSERV_FIELD("dt", dt);
  VMSERV_FIELD("tracking_noise_px", trackingNoisePx);
  VMSERV_FIELD("intermediate_tolerance_px", intermediateTolerancePx);
  VMSERV_FIELD("eps", eps);
  VMSERV_FIELD("k", k);
  VMSERV_FIELD("t", t);
  VMSERV_FIELD("n_m", nM);
  VMSERV_FIELD("n_h", nH);
  VMSERV_FIELD("free_margin_px", freeMarginPx);
  VMSERV_FIELD("plane_distance", planeDistance);
  VMSERV_FIELD("max_linear_speed", maxLinearSpeed);
  VMSERV_FIELD("max_angular_speed", maxAngularSpeed);
  VMSERV_FIELD("hold_gain", holdGain);
  VMSERV_FIELD("potential_yaw", potentialYaw);
  VMSERV_FIELD("final_gain", finalGain);
  VMSERV_FIELD("final_min_points", finalMinPoints);
  VMSERV_FIELD("converged_translation", convergedTranslation);
  VMSERV_FIELD("converged_rotation_deg", convergedRotationDeg);
  VMSERV_FIELD("converged_steps", convergedSteps);
  VMSERV_FIELD("convergence_filter", convergenceFilter);
  VMSERV_FIELD("min_tracked", minTracked);
  VMSERV_FIELD("stall_steps", stallSteps);
  VMSERV_FIELD("break_steps", breakSteps);
  VMSERV_FIELD("ransac_threshold_px", ransacThresholdPx);
  VMSERV_FIELD("seed", seed);
  VMSERV_FIELD("max_tracked", maxTracked);
  VMSERV_FIELD("klt_window", kltWindow);
  VMSERV_FIELD("klt_levels", kltLevels);
  VMSERV_FIELD("klt_min_eig", kltMinEig);
  VMSERV_FIELD("min_ncc", minNcc);
  VMSERV_FIELD("refine_radius", refineRadius);
  VMSERV_FIELD("refine_min_score", refineMinScore);
#undef VMSERV_FIELD
  p.def("validate", &ControllerParams::validate);

  py::class_<Controller>(m, "Controller", "The online controller of Section III.B.")
      .def(
          py::init([](const py::sequence &points, const py::sequence &ids, const py::sequence &Gs,
                      const CameraIntrinsics &cam, const ControllerParams &params, const py::object &images) {
            return std::make_unique<Controller>(pathFrom(points, ids, Gs, cam, images), params);
          }),
          py::arg("points"), py::arg("point_ids"), py::arg("collineations"), py::arg("camera"),
          py::arg("params"), py::arg("images") = py::none())
      .def(
          "step",
          [](Controller &c, py::handle image) {
            const auto img = checkedGreyArray(image, "image");
            StepResult r;
            {
              py::gil_scoped_release release;
              r = c.step(img.data(), static_cast<int>(img.shape(1)), static_cast<int>(img.shape(0)),
                         static_cast<std::size_t>(img.shape(1)));
            }
            return resultDict(r);
          },
          py::arg("image"), "One control iteration on the current (H, W) uint8 grey image; returns a dict.")
      .def("reset", &Controller::reset)
      .def(
          "tracked_points",
          [](const Controller &c) {
            const auto t = c.trackedPoints();
            py::array_t<long long> ids(static_cast<py::ssize_t>(t.size()));
            py::array_t<int> src(static_cast<py::ssize_t>(t.size()));
            Points2 p(t.size(), 2);
            for (std::size_t i = 0; i < t.size(); ++i) {
              ids.mutable_data()[i] = t[i].id;
              src.mutable_data()[i] = t[i].source;
              p(i, 0) = t[i].u;
              p(i, 1) = t[i].v;
            }
            return py::make_tuple(ids, fromPoints2(p), src);
          },
          "(ids (N,), pixels (N, 2), source image (N,)) of the tracked points")
      .def(
          "reprojected", [](const Controller &c, int i) { return fromPoints2(c.reprojected(i)); },
          py::arg("i"), "every point of path image i in the current image (pixels), through tG_i")
      .def("is_direct", &Controller::isDirect, py::arg("i"))
      .def("current_homography", &Controller::currentHomography, py::arg("i"))
      .def_property_readonly("num_images", [](const Controller &c) { return c.path().numImages(); })
      .def_property_readonly("free_area", [](const Controller &c) {
        const auto &f = c.freeArea();
        return py::make_tuple(f.uMin, f.vMin, f.uMax, f.vMax);
      });

  py::class_<FeatureTracker>(m, "FeatureTracker", "KLT tracking (vpKltOpencv) with a photometric check.")
      .def(py::init([](int window, int levels, double minEig, double minNcc) {
             TrackerParams p;
             p.window = window;
             p.levels = levels;
             p.minEig = minEig;
             p.minNcc = minNcc;
             return std::make_unique<FeatureTracker>(p);
           }),
           py::arg("window") = 15, py::arg("levels") = 3, py::arg("min_eig") = 1e-4, py::arg("min_ncc") = 0.7)
      .def(
          "track",
          [](FeatureTracker &t, py::handle ref, py::handle pts, py::handle cur) {
            const cv::Mat a = toGreyMat(ref, "reference"), b = toGreyMat(cur, "current");
            const Points2 p = toPoints2(pts, "points");
            std::vector<cv::Point2f> in;
            std::vector<long> ids;
            for (Eigen::Index i = 0; i < p.rows(); ++i) {
              in.emplace_back(static_cast<float>(p(i, 0)), static_cast<float>(p(i, 1)));
              ids.push_back(static_cast<long>(i));
            }
            std::vector<long> outIds;
            std::vector<cv::Point2f> out;
            {
              py::gil_scoped_release release;
              t.track(a, in, ids, b, outIds, out);
            }
            Points2 q(out.size(), 2);
            py::array_t<long long> rows(static_cast<py::ssize_t>(out.size()));
            for (std::size_t i = 0; i < out.size(); ++i) {
              q(i, 0) = out[i].x;
              q(i, 1) = out[i].y;
              rows.mutable_data()[i] = outIds[i];
            }
            return py::make_tuple(rows, fromPoints2(q));
          },
          py::arg("reference"), py::arg("points"), py::arg("current"),
          "Track (N, 2) points of the reference image into the current one: (rows kept, positions)");

  m.def(
      "saturate_twist",
      [](py::handle t, double vmax, double wmax) {
        Vector6 v = toFixed<6, 1>(t, "twist");
        const double s = saturateTwist(v, vmax, wmax);
        return py::make_tuple(v, s);
      },
      py::arg("twist"), py::arg("max_linear"), py::arg("max_angular"));

  py::class_<VisibilityPotential>(m, "VisibilityPotential", "The visibility potential of eq. (6), pixels.")
      .def(py::init([](double uMin, double uMax, double vMin, double vMax, double k, double t) {
             VisibilityPotential p;
             p.uMin = uMin;
             p.uMax = uMax;
             p.vMin = vMin;
             p.vMax = vMax;
             p.k = k;
             p.t = t;
             return p;
           }),
           py::arg("u_min"), py::arg("u_max"), py::arg("v_min"), py::arg("v_max"), py::arg("k") = 1.0,
           py::arg("t") = 0.5)
      .def("g", &VisibilityPotential::g, py::arg("x"))
      .def("dg", &VisibilityPotential::dg, py::arg("x"))
      .def(
          "evaluate",
          [](const VisibilityPotential &p, py::handle pts) {
            Points2 g;
            const double v = p.evaluate(toPoints2(pts, "pixels"), &g);
            return py::make_tuple(v, fromPoints2(g));
          },
          py::arg("pixels"), "(V, dV/d(u, v) (N, 2))");
  m.def(
      "interaction_matrix",
      [](py::handle metric, const Eigen::VectorXd &rho, double d) {
        return interactionMatrix(toPoints2(metric, "points"), rho, d);
      },
      py::arg("points"), py::arg("rho"), py::arg("d"), "2N x 6 interaction matrix [S/d, Q]");
}

} // namespace vmserv::bind
