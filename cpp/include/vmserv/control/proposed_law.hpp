#pragma once
/** \file proposed_law.hpp
 *  \brief The proposed law of Section III.B: the visibility-potential law on the attracted
 *  matching set (with the stall breaker of the selection), then, once enough points of the
 *  desired image are visible, the final stage's law until convergence. The drive of the potential
 *  and the final law are chosen for the path and the robot when the law is built or its robot is
 *  set.
 */
#include "vmserv/control/estimate_gate.hpp"
#include "vmserv/control/final_law.hpp"
#include "vmserv/control/method_law.hpp"
#include "vmserv/control/potential_drive.hpp"
#include "vmserv/control/visibility_potential_law.hpp"

#include <memory>

namespace vmserv {

/** \brief The proposed law. */
class ProposedLaw final : public MethodLaw {
public:
  ProposedLaw(const ImagePathData &path, const ControllerParams &params, const VisibilityPotential &freeArea,
              MatchingSetSelection &selection, const RobotJacobian *robot);

  StepResult step(LawContext &ctx, StepResult res) override;
  /** The potential stage asks the view to its reference image first. */
  bool asksFocusView() const override { return !m_finalStage; }
  void setRobot(const RobotJacobian *robot) override;

private:
  /** 7. Whether the final stage runs: enough points of the desired image are visible (at least
   *  final_min_points, or all of M_{N-1} when that set is smaller); then for good. */
  bool inFinalStage(LawContext &ctx);
  /** 7. The final law toward the desired image, and the convergence test. */
  StepResult finalApproach(LawContext &ctx, StepResult res);
  /** 5-6. The attracted set and the visibility-potential law, with the stall breaker. */
  StepResult potentialStage(LawContext &ctx, StepResult res);

  const ImagePathData &m_path;
  const ControllerParams &m_params;
  MatchingSetSelection &m_selection;
  VisibilityPotentialLaw m_potential;
  std::unique_ptr<PotentialDrive> m_drive;
  std::unique_ptr<FinalLaw> m_final;
  bool m_finalStage = false;
  EstimateGate m_gate;                             // the final stage's test of each X (default mode)
  std::unique_ptr<ViewGeometry::State> m_accepted; // the geometry of its last accepted X
  FinalProgress m_lastProgress;                    // the final stage's last record of progress
};

} // namespace vmserv
