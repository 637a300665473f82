// The online controller: built from an image path, fed one grey frame a step.
#include "bindings.hpp"
#include "convert.hpp"
#include "convert_image.hpp"

#include "vmserv/control/controller.hpp"

#include <pybind11/native_enum.h>
#include <pybind11/stl.h>
#include <pybind11/typing.h>

#include <cmath>
#include <tuple>

namespace vmserv::bind {

namespace {

/** Per-image depths: a (N_i,) float array, NaN allowed (a point without depth), inf not. */
Eigen::VectorXd toDepths(const py::handle &obj, const std::string &name) {
  const py::array a = asNumericArray(obj, name);
  if (a.ndim() != 1)
    throw InvalidInput(name + ": expected shape (N,), got " + shapeString(a));
  const auto d = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  Eigen::VectorXd out = Eigen::Map<const Eigen::VectorXd>(d.data(), d.shape(0));
  for (Eigen::Index k = 0; k < out.size(); ++k)
    if (std::isinf(out(k)))
      throw InvalidInput(name + ": depth " + std::to_string(k) +
                         " is infinite (NaN marks a point without depth)");
  return out;
}

ImagePathData pathFrom(const py::sequence &points, const py::sequence &ids, const py::sequence &Gs,
                       const CameraIntrinsics &cam, const py::object &greys, const py::object &depths,
                       const py::object &poses) {
  if (points.size() != ids.size())
    throw InvalidInput("image path: points and point_ids differ in length (" + std::to_string(points.size()) +
                       " and " + std::to_string(ids.size()) + ")");
  std::vector<PathImage> images(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    images[i].pixels = toPoints2(points[i], itemName("image path: points", i));
    images[i].ids = toIds(ids[i], itemName("image path: point_ids", i));
  }
  if (!greys.is_none()) {
    const auto gs = greys.cast<py::sequence>();
    if (gs.size() != 0 && gs.size() != images.size())
      throw InvalidInput("image path: images and points differ in length");
    for (std::size_t i = 0; i < gs.size(); ++i)
      images[i].grey = toGreyMat(gs[i], itemName("image path: images", i));
  }
  if (depths.is_none() != poses.is_none())
    throw InvalidInput(std::string("image path: structure: ") + (depths.is_none() ? "poses" : "depths") +
                       " given without " + (depths.is_none() ? "depths" : "poses") +
                       " (a structure needs both)");
  if (depths.is_none())
    return ImagePathData(std::move(images), toFixedList<3, 3>(Gs, "image path: collineations"), cam);
  const auto ds = depths.cast<py::sequence>();
  if (ds.size() != images.size())
    throw InvalidInput("image path: structure: depths: " + std::to_string(images.size()) + " images need " +
                       std::to_string(images.size()) + " depth arrays, got " + std::to_string(ds.size()));
  for (std::size_t i = 0; i < ds.size(); ++i)
    images[i].depths = toDepths(ds[i], itemName("image path: structure: depths", i));
  return ImagePathData(std::move(images), toFixedList<3, 3>(Gs, "image path: collineations"), cam,
                       toFixedList<4, 4>(poses.cast<py::sequence>(), "image path: structure: poses"));
}

/** The checked index of a path image. */
int pathImage(const Controller &c, int i) {
  if (i < 0 || i >= c.path().numImages())
    throw InvalidInput("i: path image index " + std::to_string(i) + " out of range [0, " +
                       std::to_string(c.path().numImages()) + ")");
  return i;
}

py::typing::Dict<py::str, py::object> resultDict(const StepResult &r) {
  py::typing::Dict<py::str, py::object> d;
  d["twist"] = r.twist;
  d["status"] = r.status;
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
  d["num_outliers"] = r.numGeometryOutliers;
  d["num_left"] = r.numLeft;
  d["num_rejected"] = r.numRejected;
  d["num_direct"] = r.numDirectImages;
  d["potential"] = r.potential;
  d["error_norm"] = r.errorNorm;
  d["condition_number"] = r.conditionNumber;
  d["saturation"] = r.saturation;
  d["visible_per_image"] = r.visiblePerImage;
  d["robot_velocity"] = Eigen::VectorXd(r.robotVelocity);
  return d;
}

constexpr const char *kStepDoc = R"doc(One control iteration on the current camera image.

Parameters
----------
image : (H, W) uint8 array
    The grey image, of the path camera's size. The first frame after construction or reset() is
    the initial image psi_0.

Returns
-------
dict
    twist (6,) float64 [vx vy vz wx wy wz] in the camera frame (m/s, rad/s), finite and within
    the speed limits; status (ControllerStatus); message (str, why the camera was stopped);
    step; i_star (-1 before the first selection); attracted (index of the attracted set);
    num_tracked, num_attracted, num_attracted_visible, num_added, num_removed, num_lost,
    num_outliers (tracks disagreeing with the view geometry: the collineations, or the pose on a
    path with structure), num_left, num_rejected, num_direct (path images whose geometry was
    estimated from their own tracks) (counts); potential (V of the attracted set);
    error_norm (||X|| in the final stage); condition_number (cond(L)); saturation (scale applied
    to the twist, 1 when not saturated); visible_per_image (list of card(V_i)); robot_velocity
    ((k,) qdot with a robot Jacobian, twist = J qdot; (0,) without).

Raises
------
ValueError
    If image is not a two-dimensional uint8 array. A frame of the wrong size gives the status
    INVALID_INPUT and a zero twist instead.)doc";

constexpr const char *kInitDoc = R"doc(The controller for an image path.

Parameters
----------
points : sequence of (N_i, 2) float arrays
    Pixel points (u, v) of each path image, initial image first, desired image last.
point_ids : sequence of (N_i,) int arrays
    Global ids of those points (a point seen in two images has one id).
collineations : sequence of (3, 3) float arrays
    Pixel homographies between consecutive path images, iG_{i+1}.
camera : CameraIntrinsics
    The camera of the path images and of the frames.
params : ControllerParams
    Validated on construction.
images : sequence of (H, W) uint8 arrays, optional
    The path images, for the guided refinement of reprojected points.
depths : sequence of (N_i,) float arrays, optional
    The local 3D structure (with poses): each point's depth Z in its own image's frame, in the
    path's global scale, NaN where it was not reconstructed. With it the controller runs the
    non-planar geometry (PnP on the points' 3D positions) and the 2.5D final servo.
poses : sequence of (4, 4) float arrays, optional
    The structure's poses iM0 (path image 0's camera frame in image i's, the path's scale), the
    first the identity.

Raises
------
ValueError
    Naming the bad argument: lengths that differ, bad shapes or dtypes, non-finite values, fewer
    than 2 images, invalid parameters.)doc";

} // namespace

void bindController(py::module_ &m) {
  py::native_enum<RobotKind>(m, "RobotKind", "enum.Enum",
                             "What a robot's velocities qdot are (Controller.set_robot_jacobian), which "
                             "decides its laws.")
      .value("GENERIC", RobotKind::Generic, "any eJe: the laws' camera twists are solved on qdot")
      .value("UNICYCLE", RobotKind::Unicycle,
             "a wheeled base, qdot = (v along x_e, omega about z_e): it drives, then turns in place")
      .finalize();
  py::class_<Controller>(m, "Controller",
                         "The online controller of Section III.B: feed it every camera frame with step() and "
                         "apply the returned twist. Thread-safe: calls from several threads are serialized "
                         "(each step runs whole, one after the other); one controller follows one camera.")
      .def(py::init([](const py::sequence &points, const py::sequence &ids, const py::sequence &Gs,
                       const CameraIntrinsics &cam, const ControllerParams &params, const py::object &images,
                       const py::object &depths, const py::object &poses) {
             return std::make_unique<Controller>(pathFrom(points, ids, Gs, cam, images, depths, poses),
                                                 params);
           }),
           py::arg("points"), py::arg("point_ids"), py::arg("collineations"), py::arg("camera"),
           py::arg("params"), py::arg("images") = py::none(), py::kw_only(), py::arg("depths") = py::none(),
           py::arg("poses") = py::none(), kInitDoc)
      .def(
          "step",
          [](Controller &c, ArrayLike image) {
            const auto img = checkedGreyArray(image, "image");
            StepResult r;
            {
              py::gil_scoped_release release;
              r = c.step(img.data(), static_cast<int>(img.shape(1)), static_cast<int>(img.shape(0)),
                         static_cast<std::size_t>(img.shape(1)));
            }
            return resultDict(r);
          },
          py::arg("image"), kStepDoc)
      // Released: reset waits for a step of another thread to end.
      .def("reset", &Controller::reset, py::call_guard<py::gil_scoped_release>(),
           "Forget the motion: the next frame is the initial image again.")
      .def(
          "set_robot_jacobian",
          [](Controller &c, ArrayLike cVe, ArrayLike eJe, ArrayLike qdotMax, RobotKind kind) {
            const py::array J = asNumericArray(eJe, "eJe");
            if (J.ndim() != 2 || J.shape(0) != 6)
              throw InvalidInput("eJe: expected shape (6, k), got " + shapeString(J));
            const auto Jd = py::array_t<double, py::array::forcecast>::ensure(J);
            Eigen::MatrixXd M(6, Jd.shape(1));
            for (py::ssize_t r = 0; r < 6; ++r)
              for (py::ssize_t k = 0; k < Jd.shape(1); ++k)
                M(r, k) = Jd.at(r, k);
            c.setRobotJacobian(toFixed<6, 6>(cVe, "cVe"), M, toVector(qdotMax, "qdot_max"), kind);
          },
          py::arg("cVe"), py::arg("eJe"), py::arg("qdot_max"),
          py::arg_v("kind", RobotKind::Generic, "RobotKind.GENERIC"),
          "Solve the laws on the robot's k velocities qdot (ViSP's L cVe eJe form): cVe (6, 6) the "
          "camera's velocity twist matrix from the robot frame e, eJe (6, k), qdot_max (k,) the "
          "largest |qdot_i|, kind (RobotKind) what the robot is. step() then returns robot_velocity (k,) "
          "and twist = cVe eJe qdot. RobotKind.UNICYCLE (eJe the unicycle's, columns e_vx and e_wz) gets "
          "its own final stage, and on a path with structure its own potential stage; RobotKind.GENERIC "
          "solves the camera laws on qdot. Only with the proposed method. Raises ValueError for bad "
          "shapes, non-finite values, non-positive bounds, or a unicycle's kind with another eJe.")
      .def("clear_robot_jacobian", &Controller::clearRobotJacobian,
           "Back to 6-DOF camera twists (robot_velocity empty).")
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
            return std::make_tuple(ids, fromPoints2(p), src);
          },
          "The points tracked after the last step: (ids (N,) int64, pixels (N, 2) float64 (u, v), index "
          "(N,) of the path image each came from).")
      .def(
          "reprojected",
          [](const Controller &c, int i) { return fromPoints2(c.reprojected(pathImage(c, i))); },
          py::arg("i"),
          "Every point of path image i transferred into the current image through tG_i: (N, 2) pixels, "
          "empty when tG_i is unknown. Raises ValueError for an index out of range.")
      .def(
          "is_direct", [](const Controller &c, int i) { return c.isDirect(pathImage(c, i)); }, py::arg("i"),
          "Whether tG_i was estimated directly (True) or composed (False) at the last step. Raises "
          "ValueError for an index out of range.")
      .def(
          "current_homography",
          [](const Controller &c, int i) { return c.currentHomography(pathImage(c, i)); }, py::arg("i"),
          "tG_i of the last step, (3, 3) pixel homography from path image i to the current image, or None "
          "if unknown. Raises ValueError for an index out of range.")
      .def(
          "current_pose", [](const Controller &c, int i) { return c.currentPose(pathImage(c, i)); },
          py::arg("i"),
          "On a path with structure: cMi (4, 4), path image i's camera in the current one (translation in "
          "the path's scale), of the last step; None on a planar path or when unknown. Raises ValueError "
          "for an index out of range.")
      .def_property_readonly(
          "has_structure", [](const Controller &c) { return c.path().hasStructure(); },
          "Whether the path carries its local 3D structure (the non-planar geometry runs).")
      .def_property_readonly(
          "num_images", [](const Controller &c) { return c.path().numImages(); },
          "Number of path images, initial and desired included.")
      .def_property_readonly(
          "params", [](const Controller &c) { return c.params(); }, "A copy of the controller's parameters.")
      .def_property_readonly(
          "free_area",
          [](const Controller &c) {
            const auto &f = c.freeArea();
            return std::make_tuple(f.uMin, f.vMin, f.uMax, f.vMax);
          },
          "The free area C_free as (u_min, v_min, u_max, v_max), pixels.");
}

} // namespace vmserv::bind
