// The private extension module vmserv._core: one bind function a concept.
#include "bindings.hpp"

#include "vmserv/types.hpp"

#ifndef VMSERV_VERSION
#define VMSERV_VERSION "0.0.0"
#endif

PYBIND11_MODULE(_core, m) {
  m.doc() = "vmserv C++ core: collineation geometry, visibility potential, control law, simulator";
  m.attr("__version__") = VMSERV_VERSION;
  pybind11::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p)
        std::rethrow_exception(p);
    } catch (const vmserv::InvalidInput &e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
  vmserv::bind::bindTypes(m);
  vmserv::bind::bindGeometry(m);
  vmserv::bind::bindScene(m);
  vmserv::bind::bindScene3d(m);
  vmserv::bind::bindControllerParams(m);
  vmserv::bind::bindFeatureTracker(m);
  vmserv::bind::bindLaw(m);
  vmserv::bind::bindController(m);
  vmserv::bind::bindMobile(m);
  vmserv::bind::bindRouteFollowing(m);
}
