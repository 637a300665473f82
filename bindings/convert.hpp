#pragma once
// Checked conversions between numpy arrays and the core's Eigen types. Every failure is a
// vmserv::InvalidInput (a Python ValueError) that names the argument and says what was wrong.
#include "vmserv/types.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <sstream>
#include <string>

namespace vmserv::bind {

namespace py = pybind11;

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

inline py::array asNumericArray(const py::handle &obj, const std::string &name) {
  if (obj.is_none())
    throw InvalidInput(name + ": expected an array, got None");
  py::array a = py::array::ensure(obj);
  if (!a)
    throw InvalidInput(name + ": expected an array-like of numbers");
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
