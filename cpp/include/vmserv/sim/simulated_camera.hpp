#pragma once
/** \file simulated_camera.hpp
 *  \brief A free-flying camera driven by camera-frame twists (ViSP's vpSimulatorCamera).
 */
#include "vmserv/geometry/pose.hpp"
#include "vmserv/types.hpp"

#include <memory>

#include <visp3/robot/vpSimulatorCamera.h>

namespace vmserv {

/** \brief A camera moving freely in 6 DOF: applying a twist v = [vx vy vz wx wy wz] (camera frame,
 *  m/s and rad/s) for dt seconds sets wMc <- wMc * exp(v dt) (vpExponentialMap::direct).
 *
 *  vpSimulatorCamera scales a twist down whenever a component exceeds its velocity limits
 *  (0.2 m/s and 0.7 rad/s by default). Here the limits are raised to kMaxTranslationVelocity and
 *  kMaxRotationVelocity, and a twist beyond them is refused (InvalidInput) rather than silently
 *  scaled, so that the motion is always exactly the exponential map of the twist given.
 */
class SimulatedCamera {
public:
  /** \brief Largest |vx|, |vy|, |vz| accepted (m/s). */
  static constexpr double kMaxTranslationVelocity = 1e6;
  /** \brief Largest |wx|, |wy|, |wz| accepted (rad/s). */
  static constexpr double kMaxRotationVelocity = 1e6;
  /** \brief Largest time step accepted (s): a control period, not a journey. With the velocity
   *  limits it bounds one motion to 6e7 m and 6e7 rad, far within the range of a double. */
  static constexpr double kMaxTimeStep = 60.0;

  /** \brief A camera at pose \p wMc (camera in world); throws InvalidInput unless it is rigid. */
  explicit SimulatedCamera(const Pose &wMc = Pose::Identity());
  ~SimulatedCamera();
  SimulatedCamera(const SimulatedCamera &other);
  SimulatedCamera &operator=(const SimulatedCamera &other);

  /** \brief The pose wMc of the camera in the world frame. */
  Pose pose() const;
  /** \brief Moves the camera to \p wMc; throws InvalidInput unless it is rigid. */
  void setPose(const Pose &wMc);
  /** \brief Applies the camera-frame twist \p v for \p dt seconds (0 <= dt <= kMaxTimeStep):
   *  wMc <- wMc exp(v dt). Throws InvalidInput on non-finite values, dt out of range, or a
   *  component beyond the limits. */
  void applyTwist(const Vector6 &v, double dt);

private:
  std::unique_ptr<vpSimulatorCamera> m_robot;
};

} // namespace vmserv
