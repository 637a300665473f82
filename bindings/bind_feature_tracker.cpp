// KLT tracking with a photometric check, as the controller uses it.
#include "bindings.hpp"
#include "convert.hpp"
#include "convert_image.hpp"

#include "vmserv/control/controller_params.hpp"
#include "vmserv/control/feature_tracker.hpp"

#include <tuple>

namespace vmserv::bind {

void bindFeatureTracker(py::module_ &m) {
  py::class_<FeatureTracker>(
      m, "FeatureTracker",
      "KLT tracking (ViSP's vpKltOpencv) with a photometric check: a track whose "
      "patch no longer matches its reference patch (zero-mean NCC) is dropped. Thread-safe: "
      "concurrent track() calls on one tracker are serialized.")
      .def(py::init([](int window, int levels, double minEig, double minNcc) {
             // The rules of the controller's settings of its own tracker.
             paramRule("klt_window").require(window, "window");
             paramRule("klt_levels").require(levels, "levels");
             paramRule("klt_min_eig").require(minEig, "min_eig");
             paramRule("min_ncc").require(minNcc, "min_ncc");
             TrackerParams p;
             p.window = window;
             p.levels = levels;
             p.minEig = minEig;
             p.minNcc = minNcc;
             return std::make_unique<FeatureTracker>(p);
           }),
           py::arg("window") = 15, py::arg("levels") = 3, py::arg("min_eig") = 1e-4, py::arg("min_ncc") = 0.7,
           "A tracker with a KLT window [px] in [3, 255] (and at most the images' smaller side), pyramid "
           "levels >= 0, a minimum eigenvalue > 0 and a "
           "minimum zero-mean NCC in (-1, 1). Raises ValueError naming a bad argument.")
      .def(
          "track",
          [](FeatureTracker &t, ArrayLike ref, ArrayLike pts, ArrayLike cur) {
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
            return std::make_tuple(rows, fromPoints2(q));
          },
          py::arg("reference"), py::arg("points"), py::arg("current"),
          "Track (N, 2) pixel points of the (H, W) uint8 reference image into the current one. Returns "
          "(rows (M,) int64 of the points kept, their (M, 2) pixel positions in the current image). "
          "Raises ValueError for bad shapes or dtypes, an empty image, images of different sizes or a "
          "point beyond single precision.");
}

} // namespace vmserv::bind
