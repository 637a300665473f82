// ControllerParams::validate(): every declared rule refuses a bad value and accepts the default and
// its boundary, the enumerations refuse values out of range, the rules between fields hold.
#include "vmserv/control/controller_params.hpp"
#include "vmserv/types.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <set>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

using namespace vmserv;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

/** Sets the parameter of Python name \p name to \p v (converted to its type); false if unknown. */
bool setByName(ControllerParams &p, const std::string &name, double v) {
  bool found = false;
  forEachParam([&](const ParamInfo &info, auto member) {
    using T = std::decay_t<decltype(p.*member)>;
    if (name != info.pyName)
      return;
    found = true;
    if constexpr (std::is_enum_v<T>)
      p.*member = static_cast<T>(static_cast<int>(v));
    else
      p.*member = static_cast<T>(v);
  });
  return found;
}

/** The message of validate(), or "" if it accepted. */
std::string refusal(const ControllerParams &p) {
  try {
    p.validate();
  } catch (const InvalidInput &e) {
    return e.what();
  }
  return "";
}

/** The rules as they were stated before the declaration list, written out independently:
 *  a value the rule refuses and one at its boundary that it accepts. */
struct Expectation {
  const char *name;
  std::vector<double> bad;
  double boundaryGood;
};

const std::vector<Expectation> &expectations() {
  static const std::vector<Expectation> e = {
      {"eps", {0.0, -1.0, kNaN, kInf}, 1e-12},
      {"k", {0.0, -0.5, kNaN, kInf}, 1e-9},
      {"t", {kNaN, kInf, -kInf}, -3.0},
      {"n_m", {0.0, -2.0}, 1.0},
      {"n_h", {3.0, 0.0}, 4.0},
      {"free_margin_px", {-1e-9, kNaN, kInf}, 0.0},
      {"plane_distance", {0.0, -0.8, kInf}, 1e-6},
      {"max_linear_speed", {0.0, kNaN}, 1e-6},
      {"max_angular_speed", {0.0, -1.0}, 1e-6},
      {"hold_gain", {0.0, kNaN}, 1e-6},
      {"final_gain", {0.0, kInf}, 1e-6},
      {"final_max_jump", {-1e-9, kNaN, kInf}, 0.0},
      {"final_min_points", {3.0}, 4.0},
      {"converged_translation", {0.0, kNaN}, 1e-9},
      {"converged_rotation_deg", {0.0, -0.1}, 1e-9},
      {"converged_steps", {0.0}, 1.0},
      {"convergence_filter", {0.0, 1.0000001, kNaN}, 1.0},
      {"min_tracked", {3.0}, 4.0},
      {"stall_time", {0.0, -1.0, kNaN, kInf}, 1e-6},
      {"ransac_threshold_px", {0.0, kInf}, 1e-6},
      {"max_tracked", {3.0}, 8.0}, // also >= min_tracked (8 by default)
      {"klt_window", {2.0, 256.0, 1e5}, 255.0},
      {"klt_levels", {-1.0}, 0.0},
      {"klt_min_eig", {0.0, -1e-4}, 1e-12},
      {"min_ncc", {-1.0, 1.0, kNaN}, -0.999},
      {"refine_radius", {-1.0}, 0.0},
      {"refine_min_score", {0.0, 1.01}, 1.0},
      {"tracking_noise_px", {-0.1, kNaN, kInf}, 0.0},
      {"dt", {0.0, -0.04, kNaN}, 1e-6},
      {"intermediate_tolerance_px", {0.0, kInf}, 1e-6},
      {"break_steps", {0.0}, 1.0},
      {"method", {-1.0, 3.0, 99.0}, 2.0},
      {"mode", {-1.0, 2.0, 99.0}, 0.0},
  };
  return e;
}

} // namespace

TEST(ControllerParams, DefaultsAreValid) {
  EXPECT_NO_THROW(ControllerParams{}.validate());
}

TEST(ControllerParams, EveryRuledParameterHasAnExpectation) {
  std::set<std::string> expected;
  for (const auto &e : expectations())
    expected.insert(e.name);
  std::set<std::string> ruled, all;
  forEachParam([&](const ParamInfo &info, auto) {
    all.insert(info.pyName);
    if (info.rule.kind != ParamRule::Kind::None)
      ruled.insert(info.pyName);
  });
  EXPECT_EQ(ruled, expected);
  // The unruled ones are exactly the bool and the seed.
  std::set<std::string> unruled;
  for (const auto &n : all)
    if (!ruled.count(n))
      unruled.insert(n);
  EXPECT_EQ(unruled, (std::set<std::string>{"potential_yaw", "seed"}));
}

TEST(ControllerParams, EveryRuleRefusesABadValueNamingThePythonField) {
  for (const auto &e : expectations()) {
    for (double bad : e.bad) {
      ControllerParams p;
      ASSERT_TRUE(setByName(p, e.name, bad)) << e.name;
      const std::string msg = refusal(p);
      EXPECT_NE(msg.find(std::string("controller parameter ") + e.name + " must"), std::string::npos)
          << e.name << " = " << bad << ": '" << msg << "'";
    }
    ControllerParams p;
    ASSERT_TRUE(setByName(p, e.name, e.boundaryGood));
    EXPECT_EQ(refusal(p), "") << e.name << " = " << e.boundaryGood;
  }
}

TEST(ControllerParams, MessagesStateTheRuleAndTheValue) {
  ControllerParams p;
  p.eps = -1.0;
  EXPECT_EQ(refusal(p), "controller parameter eps must be positive and finite, got -1");
  p = {};
  p.nH = 3;
  EXPECT_EQ(refusal(p), "controller parameter n_h must be >= 4, got 3");
  p = {};
  p.convergenceFilter = 0.0;
  EXPECT_EQ(refusal(p), "controller parameter convergence_filter must lie in (0, 1], got 0");
  p = {};
  p.minNcc = 1.0;
  EXPECT_EQ(refusal(p), "controller parameter min_ncc must lie in (-1, 1), got 1");
  p = {};
  p.freeMarginPx = -2.0;
  EXPECT_EQ(refusal(p), "controller parameter free_margin_px must be >= 0, got -2");
}

TEST(ControllerParams, EnumerationsOutOfRangeAreRefused) {
  ControllerParams p;
  p.method = static_cast<Method>(99);
  EXPECT_EQ(refusal(p), "controller parameter method must be one of PROPOSED, INTERPOLATION, SWITCHING, got "
                        "Method(99)");
  p = {};
  p.mode = static_cast<ControlMode>(99);
  EXPECT_EQ(refusal(p), "controller parameter mode must be one of PAPER, DEFAULT, got ControlMode(99)");
  p = {};
  p.method = Method::Switching;
  p.mode = ControlMode::Paper;
  EXPECT_EQ(refusal(p), "");
}

TEST(ControllerParams, MaxTrackedMustHoldMinTracked) {
  ControllerParams p;
  p.minTracked = 50;
  p.maxTracked = 49;
  EXPECT_EQ(refusal(p), "controller parameters: max_tracked (49) must be >= min_tracked (50)");
  p.maxTracked = 50;
  EXPECT_EQ(refusal(p), "");
}

TEST(ControllerParams, PythonNamesAreUniqueAndSnakeCase) {
  std::set<std::string> names;
  forEachParam([&](const ParamInfo &info, auto) {
    const std::string n = info.pyName;
    EXPECT_TRUE(names.insert(n).second) << n;
    for (char c : n)
      EXPECT_TRUE((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_') << n;
    EXPECT_GT(std::string(info.doc).size(), 0u) << n;
  });
  EXPECT_EQ(names.size(), 35u);
}

TEST(ControllerStatus, NamesAreUpperSnakeCase) {
  const std::vector<std::pair<ControllerStatus, std::string>> expected = {
      {ControllerStatus::Running, "RUNNING"},
      {ControllerStatus::FinalApproach, "FINAL_APPROACH"},
      {ControllerStatus::Converged, "CONVERGED"},
      {ControllerStatus::FeaturesLost, "FEATURES_LOST"},
      {ControllerStatus::GeometryFailed, "GEOMETRY_FAILED"},
      {ControllerStatus::NonPositiveDepth, "NON_POSITIVE_DEPTH"},
      {ControllerStatus::Stalled, "STALLED"},
      {ControllerStatus::NumericalFailure, "NUMERICAL_FAILURE"},
      {ControllerStatus::InvalidInput, "INVALID_INPUT"},
      {ControllerStatus::InitialViewMismatch, "INITIAL_VIEW_MISMATCH"},
  };
  for (const auto &[s, name] : expected)
    EXPECT_EQ(statusName(s), name);
  EXPECT_EQ(EnumTraits<ControllerStatus>::count, static_cast<int>(expected.size()));
  EXPECT_STREQ(statusName(static_cast<ControllerStatus>(99)), "UNKNOWN");
}

TEST(ControllerParams, RulesAreFoundByPythonName) {
  EXPECT_EQ(paramRule("klt_window").kind, ParamRule::Kind::Interval);
  EXPECT_EQ(paramRule("klt_window").lo, 3.0);
  EXPECT_EQ(paramRule("klt_window").describe(), "lie in [3, 255]");
  EXPECT_EQ(paramRule("min_ncc").describe(), "lie in (-1, 1)");
  EXPECT_THROW(paramRule("kltWindow"), std::out_of_range);
  EXPECT_THROW(paramRule("gain"), std::out_of_range);
}
