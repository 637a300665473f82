#pragma once
// One bind function a concept; module.cpp calls them in dependency order.
#include <pybind11/pybind11.h>

namespace vmserv::bind {
void bindTypes(pybind11::module_ &m);
void bindGeometry(pybind11::module_ &m);
void bindScene(pybind11::module_ &m);
void bindScene3d(pybind11::module_ &m);
void bindControllerParams(pybind11::module_ &m);
void bindFeatureTracker(pybind11::module_ &m);
void bindLaw(pybind11::module_ &m);
void bindController(pybind11::module_ &m);
void bindMobile(pybind11::module_ &m);
void bindRouteFollowing(pybind11::module_ &m);
} // namespace vmserv::bind
