#pragma once
// Checked conversions between numpy arrays and the core's Eigen types. Every failure is a
// vmserv::InvalidInput (a Python ValueError) that names the argument and says what was wrong.
#include "vmserv/types.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

namespace vmserv::bind {

namespace py = pybind11;

namespace detail {
inline bool anyObject(PyObject *) {
  return true;
}
} // namespace detail

/** Any Python object passed where an array is expected. It accepts everything, so that the
 *  checks (and their errors, which name the argument) stay in the converters below; its only role
 *  is the signature, where it reads numpy.typing.ArrayLike. */
class ArrayLike : public py::object {
public:
  PYBIND11_OBJECT_DEFAULT(ArrayLike, py::object, detail::anyObject)
};

/** "name[i]", the name of the i-th item of a sequence argument. */
inline std::string itemName(const std::string &name, std::size_t i) {
  return name + "[" + std::to_string(i) + "]";
}

inline std::string shapeString(const py::array &a) {
  std::ostringstream os;
  os << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i)
    os << (i ? ", " : "") << a.shape(i);
  if (a.ndim() == 1)
    os << ",";
  os << ")";
  return os.str();
}

/** \p obj as a numpy array (converted if it was array-like); InvalidInput "name: expected
 *  <expected>, got None" or "name: expected <expected>" otherwise. */
inline py::array toArray(const py::handle &obj, const std::string &name, const std::string &expected) {
  if (obj.is_none())
    throw InvalidInput(name + ": expected " + expected + ", got None");
  py::array a = py::array::ensure(obj);
  if (!a)
    throw InvalidInput(name + ": expected " + expected);
  return a;
}

/** A real numeric array (float, int or unsigned). */
inline py::array asNumericArray(const py::handle &obj, const std::string &name) {
  py::array a = toArray(obj, name, "an array");
  const char kind = a.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u')
    throw InvalidInput(name + ": expected a real numeric dtype (float or int), got dtype '" +
                       std::string(py::str(a.dtype())) + "'");
  return a;
}

/** N x 2 points (float64, float32 or int). */
inline Points2 toPoints2(const py::handle &obj, const std::string &name) {
  py::array a = asNumericArray(obj, name);
  if (a.ndim() != 2 || a.shape(1) != 2)
    throw InvalidInput(name + ": expected shape (N, 2), got " + shapeString(a));
  auto d = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  Points2 out(d.shape(0), 2);
  auto r = d.unchecked<2>();
  for (py::ssize_t i = 0; i < d.shape(0); ++i) {
    out(i, 0) = r(i, 0);
    out(i, 1) = r(i, 1);
  }
  requireFinite(out, name);
  return out;
}

/** A fixed-size matrix (3x3, 4x4) or vector. */
template <int R, int C>
inline Eigen::Matrix<double, R, C> toFixed(const py::handle &obj, const std::string &name) {
  py::array a = asNumericArray(obj, name);
  const bool vec = (C == 1);
  const bool ok =
      vec ? (a.ndim() == 1 && a.shape(0) == R) : (a.ndim() == 2 && a.shape(0) == R && a.shape(1) == C);
  if (!ok) {
    std::ostringstream os;
    os << name << ": expected shape (" << R;
    if (vec)
      os << ",)";
    else
      os << ", " << C << ")";
    os << ", got " << shapeString(a);
    throw InvalidInput(os.str());
  }
  auto d = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  Eigen::Matrix<double, R, C> out;
  const double *p = d.data();
  for (int i = 0; i < R; ++i)
    for (int j = 0; j < C; ++j)
      out(i, j) = p[i * C + j];
  requireFinite(out, name);
  return out;
}

/** A one-dimensional array of N finite values. */
inline Eigen::VectorXd toVector(const py::handle &obj, const std::string &name) {
  py::array a = asNumericArray(obj, name);
  if (a.ndim() != 1)
    throw InvalidInput(name + ": expected shape (N,), got " + shapeString(a));
  auto d = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  Eigen::VectorXd out = Eigen::Map<const Eigen::VectorXd>(d.data(), d.shape(0));
  requireFinite(out, name);
  return out;
}

/** A sequence of fixed-size matrices (the collineations of a path, a chain), each named name[i]. */
template <int R, int C>
inline std::vector<Eigen::Matrix<double, R, C>> toFixedList(const py::sequence &seq,
                                                            const std::string &name) {
  std::vector<Eigen::Matrix<double, R, C>> out;
  out.reserve(seq.size());
  for (std::size_t i = 0; i < seq.size(); ++i)
    out.push_back(toFixed<R, C>(seq[i], itemName(name, i)));
  return out;
}

/** A one-dimensional array of integers (point ids): integer dtypes, or floats that are finite
 *  and integral (a cast would turn NaN into some integer and 1.9 into 1, merging distinct ids). */
inline std::vector<long> toIds(const py::handle &obj, const std::string &name) {
  py::array a = asNumericArray(obj, name);
  if (a.ndim() != 1)
    throw InvalidInput(name + " must be one-dimensional, got shape " + shapeString(a));
  constexpr double kLimit = 9007199254740992.0; // 2^53: every integer below it is exact
  const char kind = a.dtype().kind();
  if (kind == 'f' || (kind == 'u' && a.dtype().itemsize() == 8)) {
    auto f = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
    for (py::ssize_t i = 0; i < f.shape(0); ++i) {
      const double v = f.data()[i];
      if (!std::isfinite(v) || v != std::floor(v) || std::abs(v) > kLimit) {
        std::ostringstream os;
        os << name << "[" << i << "]: a point id must be an integer (or an integral float below 2^53), got "
           << v;
        throw InvalidInput(os.str());
      }
    }
  }
  auto d = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(a);
  return std::vector<long>(d.data(), d.data() + d.shape(0));
}

/** \p obj as a bool: True, False or a numpy bool only (pybind11's conversion takes None as False
 *  and any number as its truth value); TypeError naming \p name otherwise. */
inline bool toBool(const py::handle &obj, const std::string &name) {
  if (PyBool_Check(obj.ptr()))
    return obj.ptr() == Py_True;
  const std::string type = py::str(py::type::handle_of(obj).attr("__name__"));
  if (type == "bool" || type == "bool_") // numpy.bool_ (numpy.bool in numpy 2)
    return PyObject_IsTrue(obj.ptr()) == 1;
  throw py::type_error(name + ": expected a bool (True or False), got " + type + " " +
                       std::string(py::repr(obj)));
}

/** \p value if every entry is finite; otherwise InvalidInput "what: the result is not finite
 *  (...)": the inputs, each finite, were too large or too small for a double. Every floating-point
 *  result that crosses the boundary goes through here. */
template <class M> inline const M &finiteResult(const M &value, const std::string &what) {
  for (Eigen::Index r = 0; r < value.rows(); ++r)
    for (Eigen::Index c = 0; c < value.cols(); ++c)
      if (!std::isfinite(value(r, c)))
        throw InvalidInput(what + ": the result is not finite (an input is too large or too small)");
  return value;
}
inline double finiteResult(double value, const std::string &what) {
  if (!std::isfinite(value))
    throw InvalidInput(what + ": the result is not finite (an input is too large or too small)");
  return value;
}

inline py::array_t<double> fromPoints2(const Points2 &p) {
  py::array_t<double> out({static_cast<py::ssize_t>(p.rows()), static_cast<py::ssize_t>(2)});
  auto w = out.mutable_unchecked<2>();
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    w(i, 0) = p(i, 0);
    w(i, 1) = p(i, 1);
  }
  return out;
}

} // namespace vmserv::bind

namespace pybind11::detail {
template <> struct handle_type_name<vmserv::bind::ArrayLike> {
  static constexpr auto name = const_name("numpy.typing.ArrayLike");
};
} // namespace pybind11::detail
