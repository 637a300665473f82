#include "vmserv/sim/simulated_camera.hpp"

#include <cmath>
#include <sstream>

#include <visp3/core/vpColVector.h>
#include <visp3/robot/vpSimulatorCamera.h>

namespace vmserv {

namespace {
std::unique_ptr<vpSimulatorCamera> makeRobot(const vpHomogeneousMatrix &wMc) {
  auto robot = std::make_unique<vpSimulatorCamera>();
  robot->setMaxTranslationVelocity(SimulatedCamera::kMaxTranslationVelocity);
  robot->setMaxRotationVelocity(SimulatedCamera::kMaxRotationVelocity);
  robot->setPosition(wMc);
  return robot;
}
} // namespace

SimulatedCamera::SimulatedCamera(const Pose &wMc)
    : m_robot(makeRobot(toVisp(wMc, "wMc"))) {}
SimulatedCamera::~SimulatedCamera() = default;
SimulatedCamera::SimulatedCamera(const SimulatedCamera &other)
    : m_robot(makeRobot(other.m_robot->getPosition())) {}
SimulatedCamera &SimulatedCamera::operator=(const SimulatedCamera &other) {
  if (this != &other)
    m_robot = makeRobot(other.m_robot->getPosition());
  return *this;
}

Pose SimulatedCamera::pose() const {
  return fromVisp(m_robot->getPosition());
}

void SimulatedCamera::setPose(const Pose &wMc) {
  m_robot->setPosition(toVisp(wMc, "wMc"));
}

void SimulatedCamera::applyTwist(const Vector6 &v, double dt) {
  requireFinite(v, "twist");
  if (!(dt >= 0.0 && dt <= kMaxTimeStep)) {
    std::ostringstream os;
    os << "dt: expected a time step in [0, " << kMaxTimeStep << "] s, got " << dt;
    throw InvalidInput(os.str());
  }
  for (int k = 0; k < 6; ++k) {
    const double limit = k < 3 ? kMaxTranslationVelocity : kMaxRotationVelocity;
    if (std::abs(v(k)) > limit) {
      std::ostringstream os;
      os << "twist: component " << k << " = " << v(k) << " exceeds the simulator's limit " << limit
         << (k < 3 ? " m/s" : " rad/s");
      throw InvalidInput(os.str());
    }
  }
  if (dt == 0.0)
    return;
  vpColVector vel(6);
  for (unsigned int k = 0; k < 6; ++k)
    vel[k] = v(static_cast<Eigen::Index>(k));
  m_robot->setSamplingTime(dt);
  m_robot->setVelocity(vpRobot::CAMERA_FRAME, vel);
}

} // namespace vmserv
