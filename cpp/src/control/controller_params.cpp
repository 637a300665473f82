#include "vmserv/control/controller_params.hpp"

#include "vmserv/types.hpp"

#include <cmath>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <type_traits>

namespace vmserv {

const char *statusName(ControllerStatus s) {
  return enumName(s);
}

bool ParamRule::accepts(double v) const {
  switch (kind) {
  case Kind::None:
    return true;
  case Kind::Finite:
    return std::isfinite(v);
  case Kind::Positive:
    return std::isfinite(v) && v > 0.0;
  case Kind::NonNegative:
    return std::isfinite(v) && v >= 0.0;
  case Kind::AtLeast:
    return v >= lo;
  case Kind::Interval:
    return (loOpen ? v > lo : v >= lo) && (hiOpen ? v < hi : v <= hi);
  case Kind::Enumerator:
    return false; // an enumeration is checked with isValidEnum
  }
  return false;
}

std::string ParamRule::describe() const {
  std::ostringstream os;
  switch (kind) {
  case Kind::None:
    return "be of its type";
  case Kind::Finite:
    return "be finite";
  case Kind::Positive:
    return "be positive and finite";
  case Kind::NonNegative:
    return "be >= 0";
  case Kind::AtLeast:
    os << "be >= " << lo;
    return os.str();
  case Kind::Interval:
    os << "lie in " << (loOpen ? "(" : "[") << lo << ", " << hi << (hiOpen ? ")" : "]");
    return os.str();
  case Kind::Enumerator:
    return "be one of its enumerators";
  }
  return "";
}

void ParamRule::require(double v, const std::string &what) const {
  if (accepts(v))
    return;
  std::ostringstream os;
  os << what << " must " << describe() << ", got " << v;
  throw InvalidInput(os.str());
}

namespace {

template <class E> std::string enumeratorList() {
  std::string s;
  for (int i = 0; i < EnumTraits<E>::count; ++i)
    s += std::string(i ? ", " : "") + EnumTraits<E>::values[i].name;
  return s;
}

template <class T> void check(const ParamInfo &info, const T &value) {
  const std::string what = std::string("controller parameter ") + info.pyName;
  if constexpr (std::is_enum_v<T>) {
    if (!isValidEnum(value))
      throw InvalidInput(what + " must be one of " + enumeratorList<T>() + ", got " + EnumTraits<T>::name +
                         "(" + std::to_string(static_cast<int>(value)) + ")");
  } else {
    info.rule.require(static_cast<double>(value), what);
  }
}

} // namespace

ParamRule paramRule(const std::string &pyName) {
  std::optional<ParamRule> rule;
  forEachParam([&](const ParamInfo &info, auto) {
    if (pyName == info.pyName)
      rule = info.rule;
  });
  if (!rule)
    throw std::out_of_range("no controller parameter is named '" + pyName + "'");
  return *rule;
}

void ControllerParams::validate() const {
  forEachParam([this](const ParamInfo &info, auto member) { check(info, this->*member); });
  if (maxTracked < minTracked)
    throw InvalidInput("controller parameters: max_tracked (" + std::to_string(maxTracked) +
                       ") must be >= min_tracked (" + std::to_string(minTracked) + ")");
}

} // namespace vmserv
