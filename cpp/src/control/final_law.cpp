#include "vmserv/control/final_law.hpp"

#include "vmserv/control/final_servo.hpp"
#include "vmserv/control/step_outcome.hpp"
#include "vmserv/control/structure_final_servo.hpp"
#include "vmserv/control/unicycle_final_law.hpp"

#include <cmath>

namespace vmserv {

namespace {

// The hybrid servo on X = [t/d, theta u] (a planar path).
class HybridFinal final : public FinalLaw {
public:
  explicit HybridFinal(const FinalServoParams &p)
      : m_servo(p) {}
  bool command(const ViewToImage &view, LawContext &, StepResult &res, FinalProgress &progress) override {
    res.twist = m_servo.twist(view.partialPose);
    progress = {0, view.partialPose.norm()};
    return true;
  }

private:
  FinalServo m_servo;
};

// The 2.5D servo on the pose and the desired image's centroid (a path with structure).
class StructureFinal final : public FinalLaw {
public:
  explicit StructureFinal(const StructureFinalServoParams &p)
      : m_servo(p) {}
  bool command(const ViewToImage &view, LawContext &ctx, StepResult &res, FinalProgress &progress) override {
    if (!view.centroid) {
      res = stopStep(res, ControllerStatus::GeometryFailed, "final stage: the view has no reference point",
                     ctx.numTracked);
      return false;
    }
    try {
      res.twist = m_servo.twist(view.partialPose, *view.centroid);
    } catch (const InvalidInput &e) {
      res = stopStep(res, ControllerStatus::NonPositiveDepth, std::string("final stage: ") + e.what(),
                     ctx.numTracked);
      return false;
    }
    progress = {0, view.partialPose.norm()};
    return true;
  }

private:
  StructureFinalServo m_servo;
};

// A camera law solved on a robot's k velocities: qdot = J^+ T within its bounds, twist = J qdot.
class OnRobot final : public FinalLaw {
public:
  OnRobot(std::unique_ptr<FinalLaw> camera, const RobotJacobian &robot)
      : m_camera(std::move(camera))
      , m_robot(robot) {}
  bool command(const ViewToImage &view, LawContext &ctx, StepResult &res, FinalProgress &progress) override {
    if (!m_camera->command(view, ctx, res, progress))
      return false;
    res.robotVelocity = m_robot.project(res.twist);
    res.saturation = m_robot.saturate(res.robotVelocity);
    res.twist = m_robot.twist(res.robotVelocity);
    return true;
  }

private:
  std::unique_ptr<FinalLaw> m_camera;
  const RobotJacobian &m_robot;
};

// A unicycle drives to the goal's position, then turns in place to its heading. Its progress:
// the distance to the goal's position while it drives there (its heading error may grow
// meanwhile, and so may ||X||), then its heading error; a drive and a turn after the position was
// left again are later stages (UnicycleFinalLaw::stage).
class UnicycleFinal final : public FinalLaw {
public:
  UnicycleFinal(const UnicycleFinalParams &p, const RobotJacobian &robot)
      : m_law(p)
      , m_robot(robot) {}
  bool command(const ViewToImage &view, LawContext &, StepResult &res, FinalProgress &progress) override {
    const Vector6 &X = view.partialPose;
    res.robotVelocity = m_law.velocity(X, m_robot);
    res.saturation = m_robot.saturate(res.robotVelocity);
    res.twist = m_robot.twist(res.robotVelocity);
    const BaseGoal g = m_law.goal(X, m_robot.cMe());
    progress = {m_law.stage(), m_law.turningInPlace() ? std::abs(g.heading) : std::hypot(g.x, g.y)};
    return true;
  }

private:
  UnicycleFinalLaw m_law;
  const RobotJacobian &m_robot;
};

} // namespace

std::unique_ptr<FinalLaw> makeFinalLaw(const ImagePathData &path, const ControllerParams &p,
                                       const RobotJacobian *robot) {
  if (robot && robot->kind() == RobotKind::Unicycle)
    // the position is reached under half the tolerance; while the base turns in place its
    // estimate wanders by a few millimetres (2 m under a ceiling): it drives again only beyond
    // twice the tolerance, not to chatter between driving and turning
    return std::make_unique<UnicycleFinal>(UnicycleFinalParams{p.finalGain, p.planeDistance,
                                                               0.5 * p.convergedTranslation,
                                                               2.0 * p.convergedTranslation},
                                           *robot);
  std::unique_ptr<FinalLaw> camera;
  if (path.hasStructure())
    camera = std::make_unique<StructureFinal>(StructureFinalServoParams{p.finalGain, p.planeDistance});
  else
    camera = std::make_unique<HybridFinal>(FinalServoParams{p.finalGain, p.planeDistance});
  if (robot)
    return std::make_unique<OnRobot>(std::move(camera), *robot);
  return camera;
}

} // namespace vmserv
