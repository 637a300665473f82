#pragma once
#include <pybind11/pybind11.h>

namespace vmserv::bind {
void bindTypes(pybind11::module_ &m);
void bindGeometry(pybind11::module_ &m);
void bindScene(pybind11::module_ &m);
void bindScene3d(pybind11::module_ &m);
void bindController(pybind11::module_ &m);
} // namespace vmserv::bind
