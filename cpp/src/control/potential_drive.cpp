#include "vmserv/control/potential_drive.hpp"

#include "vmserv/control/unicycle_final_law.hpp"

namespace vmserv {

namespace {

// A 6-DOF camera: the law's twist in its mode.
class CameraDrive final : public PotentialDrive {
public:
  explicit CameraDrive(const VisibilityPotentialLaw &law)
      : m_law(law) {}
  void drive(const Eigen::MatrixXd &L, const Eigen::VectorXd &gradient, const ViewToImage &view,
             StepResult &res) const override {
    res.twist = m_law.twist(L, gradient, view, res.conditionNumber);
  }

private:
  const VisibilityPotentialLaw &m_law;
};

// Only the robot's k DOF: qdot = -eps (L J)^+ grad, saturated, twist = J qdot.
class RobotDrive final : public PotentialDrive {
public:
  RobotDrive(double eps, const RobotJacobian &robot)
      : m_eps(eps)
      , m_robot(robot) {}
  void drive(const Eigen::MatrixXd &L, const Eigen::VectorXd &gradient, const ViewToImage &,
             StepResult &res) const override {
    res.robotVelocity = m_robot.descend(L, gradient, m_eps, res.conditionNumber);
    res.saturation = m_robot.saturate(res.robotVelocity);
    res.twist = m_robot.twist(res.robotVelocity);
  }

private:
  double m_eps;
  const RobotJacobian &m_robot;
};

// A unicycle with a forward-looking camera follows the reference image's view.
class UnicycleFollow final : public PotentialDrive {
public:
  UnicycleFollow(const UnicycleFinalParams &p, const RobotJacobian &robot)
      : m_follow(p)
      , m_robot(robot) {}
  void drive(const Eigen::MatrixXd &, const Eigen::VectorXd &, const ViewToImage &view,
             StepResult &res) const override {
    res.robotVelocity = m_follow.followVelocity(view.partialPose, m_robot);
    res.saturation = m_robot.saturate(res.robotVelocity);
    res.twist = m_robot.twist(res.robotVelocity);
    res.conditionNumber = 1.0;
  }

private:
  UnicycleFinalLaw m_follow;
  const RobotJacobian &m_robot;
};

} // namespace

std::unique_ptr<PotentialDrive> makePotentialDrive(const VisibilityPotentialLaw &law,
                                                   const ImagePathData &path, const RobotJacobian *robot) {
  const PotentialLawParams &p = law.params();
  if (!robot)
    return std::make_unique<CameraDrive>(law);
  if (robot->kind() == RobotKind::Unicycle && path.hasStructure()) {
    UnicycleFinalParams follow;
    follow.gain = p.holdGain;
    follow.planeDistance = p.planeDistance;
    return std::make_unique<UnicycleFollow>(follow, *robot);
  }
  return std::make_unique<RobotDrive>(p.eps, *robot);
}

} // namespace vmserv
