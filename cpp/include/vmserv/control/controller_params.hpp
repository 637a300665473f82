#pragma once
/** \file controller_params.hpp
 *  \brief The controller's enumerations (law mode, method, step status) and its parameters, each
 *  declared once: the lists below generate the C++ declarations, the checks of
 *  ControllerParams::validate() and the Python bindings (names, docstrings).
 */
#include <cstdint>
#include <string>

namespace vmserv {

// ---------------------------------------------------------------------------------------------
// Enumerations: X(C++ enumerator, Python name, doc). Values are 0, 1, ... in the order listed.

/** \brief The values of ControlMode. */
#define VMSERV_CONTROL_MODE_VALUES(X)                                                                        \
  X(Paper, "PAPER", "the law as written: attracts M_{i*}, full 6-DOF pseudo-inverse, no stall breaker")      \
  X(Default, "DEFAULT",                                                                                      \
    "attracts M_{i*+1}; the potential drives (vx, vy, wz), (vz, wx, wy) hold the plane view")

/** \brief The values of Method. */
#define VMSERV_METHOD_VALUES(X)                                                                              \
  X(Proposed, "PROPOSED", "the visibility potential (Section III.B), in the mode of ControllerParams::mode") \
  X(Interpolation, "INTERPOLATION",                                                                          \
    "comparison (a): the displacement of each consecutive pair interpolated into desired feature "           \
    "trajectories followed by IBVS, converging to every image")                                              \
  X(Switching, "SWITCHING",                                                                                  \
    "comparison (b): IBVS to the next image, switched once N_h of its points are visible")

/** \brief The values of ControllerStatus. */
#define VMSERV_CONTROLLER_STATUS_VALUES(X)                                                                   \
  X(Running, "RUNNING", "visibility-potential stage")                                                        \
  X(FinalApproach, "FINAL_APPROACH", "hybrid servo on X toward the desired image")                           \
  X(Converged, "CONVERGED", "at the desired pose (filtered X below the thresholds): zero twist")             \
  X(FeaturesLost, "FEATURES_LOST", "too few tracked points: zero twist until they are found again")          \
  X(GeometryFailed, "GEOMETRY_FAILED",                                                                       \
    "the view geometry (the current collineations, or the pose on a path with structure) could not be "      \
    "estimated or used: zero twist")                                                                         \
  X(NonPositiveDepth, "NON_POSITIVE_DEPTH", "a depth ratio was not positive: zero twist")                    \
  X(Stalled, "STALLED", "no progress for too many steps: zero twist (terminal until reset)")                 \
  X(NumericalFailure, "NUMERICAL_FAILURE", "the law gave a non-finite twist: zero twist")                    \
  X(InvalidInput, "INVALID_INPUT", "the image was unusable (size, emptiness): zero twist")                   \
  X(InitialViewMismatch, "INITIAL_VIEW_MISMATCH",                                                            \
    "the first frame does not show the initial path image (too few of its points found): zero twist, "       \
    "not started")

/** \brief Other names of ControllerStatus values, X(C++ enumerator, Python name): accepted where a
 *  status is read back by name (ControllerStatus["COLLINEATION_FAILED"] in logs and summaries that
 *  carry it), never given to a step's status. */
#define VMSERV_CONTROLLER_STATUS_ALIASES(X) X(GeometryFailed, "COLLINEATION_FAILED")

#define VMSERV_ENUMERATOR_(cpp, py, doc) cpp,

/** \brief Which law: the paper's as written, or the default with the additions that make it converge. */
enum class ControlMode { VMSERV_CONTROL_MODE_VALUES(VMSERV_ENUMERATOR_) };

/** \brief The control method: the proposed law, or one of the comparison methods of Section IV,
 *  all on the same perception (tracking, collineations, reprojection). */
enum class Method { VMSERV_METHOD_VALUES(VMSERV_ENUMERATOR_) };

/** \brief What a step did, or why it stopped the camera. */
enum class ControllerStatus { VMSERV_CONTROLLER_STATUS_VALUES(VMSERV_ENUMERATOR_) };

#undef VMSERV_ENUMERATOR_

/** \brief One enumerator's Python name (UPPER_SNAKE_CASE) and doc. */
struct EnumValueInfo {
  const char *name;
  const char *doc;
};

/** \brief What is known of an enumeration: its name, doc and values (EnumTraits<E>::values[i] is
 *  the enumerator of value i). Specialized for the enumerations above. */
template <class E> struct EnumTraits;

#define VMSERV_ENUM_INFO_(cpp, py, doc) EnumValueInfo{py, doc},
#define VMSERV_ENUM_TRAITS_(Type, Doc, LIST)                                                                 \
  template <> struct EnumTraits<Type> {                                                                      \
    static constexpr const char *name = #Type;                                                               \
    static constexpr const char *doc = Doc;                                                                  \
    static constexpr EnumValueInfo values[] = {LIST(VMSERV_ENUM_INFO_)};                                     \
    static constexpr int count = static_cast<int>(sizeof(values) / sizeof(values[0]));                       \
  };
VMSERV_ENUM_TRAITS_(ControlMode, "Which law: the paper's as written, or the default one that converges.",
                    VMSERV_CONTROL_MODE_VALUES)
VMSERV_ENUM_TRAITS_(Method, "The control method: the proposed law or a comparison method of Section IV.",
                    VMSERV_METHOD_VALUES)
VMSERV_ENUM_TRAITS_(ControllerStatus, "What a controller step did, or why it stopped the camera.",
                    VMSERV_CONTROLLER_STATUS_VALUES)
#undef VMSERV_ENUM_TRAITS_
#undef VMSERV_ENUM_INFO_

/** \brief Whether \p e is one of the enumerators of its type (an int cast to it may not be). */
template <class E> constexpr bool isValidEnum(E e) {
  return static_cast<int>(e) >= 0 && static_cast<int>(e) < EnumTraits<E>::count;
}

/** \brief The enumerator's name in UPPER_SNAKE_CASE, or "UNKNOWN" for a value out of range. */
template <class E> constexpr const char *enumName(E e) {
  return isValidEnum(e) ? EnumTraits<E>::values[static_cast<int>(e)].name : "UNKNOWN";
}

/** \brief The status's name in UPPER_SNAKE_CASE, as printed and logged. */
const char *statusName(ControllerStatus s);

// ---------------------------------------------------------------------------------------------
// Parameters.

/** \brief The validation rule of one parameter (checked by ControllerParams::validate()). */
struct ParamRule {
  /** \brief The kind of rule. */
  enum class Kind {
    None,        ///< any value of the type (bool, seed)
    Finite,      ///< any finite value
    Positive,    ///< > 0 and finite
    NonNegative, ///< >= 0 and finite
    AtLeast,     ///< >= lo (integers)
    Interval,    ///< in the interval lo..hi, each end open or closed
    Enumerator   ///< one of the enumerators of the field's enumeration
  };
  Kind kind = Kind::None;
  double lo = 0.0;
  double hi = 0.0;
  bool loOpen = false;
  bool hiOpen = false;

  static constexpr ParamRule none() { return {Kind::None}; }
  static constexpr ParamRule finite() { return {Kind::Finite}; }
  static constexpr ParamRule positive() { return {Kind::Positive}; }
  static constexpr ParamRule nonNegative() { return {Kind::NonNegative}; }
  static constexpr ParamRule atLeast(int n) { return {Kind::AtLeast, static_cast<double>(n)}; }
  /** \brief lo <= v <= hi: the interval [lo, hi]. */
  static constexpr ParamRule closed(double lo, double hi) { return {Kind::Interval, lo, hi, false, false}; }
  /** \brief lo < v <= hi: the interval (lo, hi]. */
  static constexpr ParamRule openClosed(double lo, double hi) {
    return {Kind::Interval, lo, hi, true, false};
  }
  /** \brief lo < v < hi: the interval (lo, hi). */
  static constexpr ParamRule open(double lo, double hi) { return {Kind::Interval, lo, hi, true, true}; }
  static constexpr ParamRule enumerator() { return {Kind::Enumerator}; }

  /** \brief Whether a numeric value satisfies the rule (Enumerator: use isValidEnum). */
  bool accepts(double v) const;
  /** \brief What the rule asks, after "must": "be positive and finite", "lie in (0, 1]", ... */
  std::string describe() const;
  /** \brief Throws InvalidInput "<what> must <describe()>, got <v>" unless accepts(v). */
  void require(double v, const std::string &what) const;
};

/** \brief What is declared of one parameter. */
struct ParamInfo {
  const char *cppName; ///< the C++ member
  const char *pyName;  ///< the Python attribute (and the name in error messages)
  ParamRule rule;      ///< the validation rule
  const char *unit;    ///< its unit ("" when it has none)
  const char *doc;     ///< what it is
};

/** \brief Every controller parameter:
 *  X(type, C++ name, Python name, default, rule, unit, doc). */
#define VMSERV_CONTROLLER_PARAMS(X)                                                                          \
  X(Method, method, "method", Method::Proposed, ParamRule::enumerator(), "",                                 \
    "the control method: the proposed law or a comparison method")                                           \
  X(ControlMode, mode, "mode", ControlMode::Default, ParamRule::enumerator(), "",                            \
    "the law of the proposed method: the paper's as written or the default one")                             \
  X(double, eps, "eps", 2e-3, ParamRule::positive(), "m/s per unit gradient", "gain of the potential stage") \
  X(double, k, "k", 1.0, ParamRule::positive(), "1/px", "potential sharpness")                               \
  X(double, t, "t", 0.5, ParamRule::finite(), "", "potential offset (no effect on the gradient)")            \
  X(int, nM, "n_m", 6, ParamRule::atLeast(1), "points",                                                      \
    "N_M: visible points of a matching set for it to count in i*")                                           \
  X(int, nH, "n_h", 25, ParamRule::atLeast(4), "points",                                                     \
    "N_h: tracked points of an image for a direct collineation")                                             \
  X(double, freeMarginPx, "free_margin_px", 20.0, ParamRule::nonNegative(), "px",                            \
    "C_free is the image shrunk by this margin")                                                             \
  X(double, planeDistance, "plane_distance", 0.8, ParamRule::positive(), "m",                                \
    "the assumed distance d from the path views to the plane")                                               \
  X(double, maxLinearSpeed, "max_linear_speed", 0.1, ParamRule::positive(), "m/s",                           \
    "bound on |v|; the whole twist is scaled, direction kept")                                               \
  X(double, maxAngularSpeed, "max_angular_speed", 0.4, ParamRule::positive(), "rad/s",                       \
    "bound on |w|; the whole twist is scaled, direction kept")                                               \
  X(double, holdGain, "hold_gain", 1.0, ParamRule::positive(), "1/s",                                        \
    "default mode: gain holding (vz, wx, wy)")                                                               \
  X(bool, potentialYaw, "potential_yaw", false, ParamRule::none(), "",                                       \
    "default mode: the potential also drives wz (else wz = 0 until the final stage; see docs/method.md)")    \
  X(double, finalMaxJump, "final_max_jump", 0.02, ParamRule::nonNegative(), "",                              \
    "default mode, final stage: an estimate of X farther from the last one than the motion commanded "       \
    "since allows, plus this, holds the robot still (an occluded view); 0: no test")                         \
  X(double, finalGain, "final_gain", 1.0, ParamRule::positive(), "1/s", "gain of the final hybrid servo")    \
  X(int, finalMinPoints, "final_min_points", 25, ParamRule::atLeast(4), "points",                            \
    "tracked points of the desired image to start the final stage")                                          \
  X(double, convergedTranslation, "converged_translation", 1e-3, ParamRule::positive(), "m",                 \
    "|t/d| * plane_distance under which the camera is at the goal")                                          \
  X(double, convergedRotationDeg, "converged_rotation_deg", 0.1, ParamRule::positive(), "deg",               \
    "theta under which the camera is at the goal")                                                           \
  X(int, convergedSteps, "converged_steps", 10, ParamRule::atLeast(1), "steps",                              \
    "consecutive steps below both thresholds to converge")                                                   \
  X(double, convergenceFilter, "convergence_filter", 0.3, ParamRule::openClosed(0.0, 1.0), "",               \
    "exponential filter weight of a new X in the convergence test")                                          \
  X(int, minTracked, "min_tracked", 8, ParamRule::atLeast(4), "points",                                      \
    "fewer tracked points: FEATURES_LOST")                                                                   \
  X(double, stallTime, "stall_time", 6.0, ParamRule::positive(), "s",                                        \
    "time without progress before STALLED, in steps of dt (150 steps at the default dt)")                    \
  X(double, ransacThresholdPx, "ransac_threshold_px", 2.0, ParamRule::positive(), "px",                      \
    "inlier threshold of the current collineations")                                                         \
  X(std::uint32_t, seed, "seed", 1, ParamRule::none(), "", "seed of every random estimator")                 \
  X(int, maxTracked, "max_tracked", 400, ParamRule::atLeast(4), "points",                                    \
    "tracker capacity (at least min_tracked)")                                                               \
  X(int, kltWindow, "klt_window", 15, ParamRule::closed(3, 255), "px",                                       \
    "KLT window (at most the image's smaller side too)")                                                     \
  X(int, kltLevels, "klt_levels", 3, ParamRule::atLeast(0), "levels", "KLT pyramid levels")                  \
  X(double, kltMinEig, "klt_min_eig", 1e-4, ParamRule::positive(), "", "KLT minimum eigenvalue threshold")   \
  X(double, minNcc, "min_ncc", 0.7, ParamRule::open(-1.0, 1.0), "",                                          \
    "photometric check of the tracks (zero-mean NCC)")                                                       \
  X(int, refineRadius, "refine_radius", 8, ParamRule::atLeast(0), "px",                                      \
    "search radius of the guided refinement of reprojected points; 0 disables it")                           \
  X(double, refineMinScore, "refine_min_score", 0.8, ParamRule::openClosed(0.0, 1.0), "",                    \
    "a reprojected point is added only if its path-image patch, warped by tG_i, matches this well (NCC)")    \
  X(double, trackingNoisePx, "tracking_noise_px", 0.0, ParamRule::nonNegative(), "px",                       \
    "fault injection: Gaussian noise added to every KLT measurement (seeded); 0 in normal use")              \
  X(double, dt, "dt", 0.04, ParamRule::positive(), "s", "control period, for the timing of method (a)")      \
  X(double, intermediateTolerancePx, "intermediate_tolerance_px", 1.0, ParamRule::positive(), "px",          \
    "method (a): mean feature error at which an intermediate image is reached")                              \
  X(int, breakSteps, "break_steps", 40, ParamRule::atLeast(1), "steps",                                      \
    "default mode: steps without potential decrease before the attracted set moves on (stall breaker)")

/** \brief Controller parameters: the fields of VMSERV_CONTROLLER_PARAMS with their defaults. */
struct ControllerParams {
#define VMSERV_PARAM_MEMBER_(type, cpp, py, def, rule, unit, doc) type cpp = def;
  VMSERV_CONTROLLER_PARAMS(VMSERV_PARAM_MEMBER_)
#undef VMSERV_PARAM_MEMBER_

  /** \brief Throws InvalidInput naming (by its Python name) the first parameter that breaks its
   *  rule, then checks the rules between fields (max_tracked >= min_tracked). */
  void validate() const;
};

/** \brief Calls f(const ParamInfo &, member pointer) for every parameter, in declaration order:
 *  one visitor for the checks, the bindings and the tests. */
template <class F> void forEachParam(F &&f) {
#define VMSERV_PARAM_VISIT_(type, cpp, py, def, rule, unit, doc)                                             \
  f(ParamInfo{#cpp, py, rule, unit, doc}, &ControllerParams::cpp);
  VMSERV_CONTROLLER_PARAMS(VMSERV_PARAM_VISIT_)
#undef VMSERV_PARAM_VISIT_
}

/** \brief The declared rule of the parameter of Python name \p pyName (e.g. for a function that
 *  takes the same setting on its own); throws std::out_of_range for an unknown name. */
ParamRule paramRule(const std::string &pyName);

} // namespace vmserv
