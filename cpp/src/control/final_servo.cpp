#include "vmserv/control/final_servo.hpp"

namespace vmserv {

Vector6 FinalServo::twist(const Vector6 &X) const {
  Vector6 T;
  T.head<3>() = -m_params.gain * m_params.planeDistance * X.head<3>();
  T.tail<3>() = -m_params.gain * X.tail<3>();
  return T;
}

} // namespace vmserv
