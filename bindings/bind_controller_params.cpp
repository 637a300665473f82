// The controller's enumerations (true enum.Enum subclasses) and ControllerParams, generated from
// the declarations of vmserv/control/controller_params.hpp.
#include "bindings.hpp"
#include "convert.hpp"

#include "vmserv/control/controller_params.hpp"

#include <pybind11/native_enum.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <initializer_list>
#include <iomanip>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>

namespace vmserv::bind {

namespace {

/** The enumeration \p E, with other names \p aliases of some values (Python enum aliases: not
 *  listed when iterating, found by name and by attribute). */
template <class E>
void bindEnum(py::module_ &m, std::initializer_list<std::pair<const char *, E>> aliases = {}) {
  using T = EnumTraits<E>;
  py::native_enum<E> e(m, T::name, "enum.Enum", T::doc);
  for (int i = 0; i < T::count; ++i)
    e.value(T::values[i].name, static_cast<E>(i), T::values[i].doc);
  for (const auto &[name, value] : aliases)
    e.value(name, value); // no doc: the value's own
  e.finalize();
}

/** \p v as Python's repr writes it: the fewest significant digits that read back as \p v, in
 *  fixed notation for exponents -4..15 (0.002, 20.0), else in scientific notation (1e-12). */
std::string floatLiteral(double v) {
  if (!std::isfinite(v))
    return std::isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf");
  if (v == 0.0)
    return "0.0";
  int digits = 1;
  for (; digits < 17; ++digits) {
    std::ostringstream probe;
    probe << std::scientific << std::setprecision(digits - 1) << v;
    // strtod, not stod: stod throws out_of_range on a subnormal value such as 1e-308.
    if (std::strtod(probe.str().c_str(), nullptr) == v)
      break;
  }
  const int exponent = static_cast<int>(std::floor(std::log10(std::fabs(v))));
  std::ostringstream os;
  if (exponent >= -4 && exponent < 16)
    os << std::fixed << std::setprecision(std::max(digits - 1 - exponent, 1)) << v;
  else
    os << std::scientific << std::setprecision(digits - 1) << v;
  return os.str();
}

/** A value as Python writes it: 0.002, 25, True, Method.PROPOSED. */
template <class T> std::string pythonLiteral(const T &v) {
  if constexpr (std::is_enum_v<T>)
    return std::string(EnumTraits<T>::name) + "." + enumName(v);
  else if constexpr (std::is_same_v<T, bool>)
    return v ? "True" : "False";
  else if constexpr (std::is_floating_point_v<T>)
    return floatLiteral(v);
  else
    return std::to_string(v);
}

template <class T> std::string pythonType() {
  if constexpr (std::is_enum_v<T>)
    return EnumTraits<T>::name;
  else if constexpr (std::is_same_v<T, bool>)
    return "bool";
  else if constexpr (std::is_integral_v<T>)
    return "int";
  else
    return "float";
}

} // namespace

void bindControllerParams(py::module_ &m) {
  bindEnum<ControlMode>(m);
  bindEnum<Method>(m);
#define VMSERV_ALIAS_(cpp, py) std::pair<const char *, ControllerStatus>{py, ControllerStatus::cpp},
  bindEnum<ControllerStatus>(m, {VMSERV_CONTROLLER_STATUS_ALIASES(VMSERV_ALIAS_)});
#undef VMSERV_ALIAS_

  py::class_<ControllerParams> p(
      m, "ControllerParams",
      "Parameters of the controller, with their defaults. Assigning a value of the "
      "wrong type raises TypeError; validate() checks the values.");
  p.def(py::init<>(), "The default parameters.");
  const ControllerParams defaults;
  forEachParam([&](const ParamInfo &info, auto member) {
    using T = std::decay_t<decltype(defaults.*member)>;
    std::ostringstream doc;
    doc << pythonType<T>() << ": " << info.doc;
    if (*info.unit)
      doc << " [" << info.unit << "]";
    doc << ". Default " << pythonLiteral(defaults.*member) << ".";
    if (info.rule.kind != ParamRule::Kind::None && info.rule.kind != ParamRule::Kind::Enumerator)
      doc << " Must " << info.rule.describe() << ".";
    if constexpr (std::is_same_v<T, bool>) // pybind11 would take None, 2.5 or nan as a bool
      p.def_property(
          info.pyName, [member](const ControllerParams &c) { return c.*member; },
          [member, name = std::string(info.pyName)](ControllerParams &c, const py::object &v) {
            c.*member = toBool(v, name);
          },
          doc.str().c_str());
    else
      p.def_readwrite(info.pyName, member, doc.str().c_str());
  });
  p.def("validate", &ControllerParams::validate,
        "Check every parameter against its rule and the rules between them (max_tracked >= min_tracked). "
        "Raises ValueError naming the first bad parameter.");
  p.def(
      "__repr__",
      [](const ControllerParams &params) {
        std::ostringstream os;
        os << "ControllerParams(";
        bool first = true;
        forEachParam([&](const ParamInfo &info, auto member) {
          os << (first ? "" : ", ") << info.pyName << "=" << pythonLiteral(params.*member);
          first = false;
        });
        os << ")";
        return os.str();
      },
      "ControllerParams(method=..., mode=..., eps=..., ...): every field and its value.");
}

} // namespace vmserv::bind
