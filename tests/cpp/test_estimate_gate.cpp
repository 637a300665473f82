// The final stage's plausibility test of X against exact kinematics: X of a camera that moves as
// commanded, X = X0 - [v / d, w] t for the decoupled servo, and estimates that jump.
#include "vmserv/control/estimate_gate.hpp"

#include <gtest/gtest.h>

using namespace vmserv;

namespace {
constexpr double kDt = 0.04, kD = 2.0;

Vector6 rotationX(double theta) {
  Vector6 X = Vector6::Zero();
  X(5) = theta;
  return X;
}
} // namespace

TEST(EstimateGate, AcceptsTheEstimatesOfACameraMovingAsCommanded) {
  EstimateGate gate({0.02, kD});
  // turning at the largest rate (0.4 rad/s) and driving at 0.1 m/s: each step's X moves by
  // 0.016 rad and 0.002 in t/d, less than the bound, and so does every step of a slower run
  Vector6 X = Vector6::Zero();
  X(0) = 0.3;
  X(5) = 1.0;
  Vector6 twist = Vector6::Zero();
  twist(0) = -0.1;
  twist(5) = -0.4;
  for (int k = 0; k < 50; ++k) {
    ASSERT_TRUE(gate.accept(X)) << "step " << k;
    gate.commanded(twist, kDt);
    X.head<3>() += twist.head<3>() / kD * kDt;
    X.tail<3>() += twist.tail<3>() * kDt;
  }
}

TEST(EstimateGate, RefusesAJumpWhileStillAndAcceptsTheViewAgainWhenItReturns) {
  EstimateGate gate({0.02, kD});
  ASSERT_TRUE(gate.accept(rotationX(0.01)));
  gate.commanded(Vector6::Zero(), kDt);
  // still, nearly at the goal: an estimate 0.3 rad away is the view's change, not the camera's
  EXPECT_FALSE(gate.accept(rotationX(0.31)));
  EXPECT_NEAR(gate.lastJump(), 0.3, 1e-12);
  EXPECT_NEAR(gate.lastBound(), 0.02 + 0.2 * 0.01, 1e-12);
  EXPECT_FALSE(gate.accept(rotationX(-0.5))); // still refused: the reference is kept
  EXPECT_TRUE(gate.accept(rotationX(0.012))); // the view back: the camera where it was
  // a commanded turn of 0.4 rad/s for 10 steps allows a move of 2 x 0.16 rad since the reference
  for (int k = 0; k < 10; ++k)
    gate.commanded(rotationX(0.4), kDt);
  EXPECT_TRUE(gate.accept(rotationX(0.012 + 0.16)));
}

TEST(EstimateGate, TenAgreeingRefusedEstimatesReplaceAWrongReference) {
  EstimateGate gate({0.02, kD});
  ASSERT_TRUE(gate.accept(rotationX(0.5))); // a wrong first estimate
  for (int k = 0; k < 9; ++k)
    EXPECT_FALSE(gate.accept(rotationX(0.8 + 1e-3 * k))) << k;
  EXPECT_TRUE(gate.accept(rotationX(0.809))); // the tenth that agrees: the new reference
  EXPECT_TRUE(gate.accept(rotationX(0.81)));
  // refused estimates that do not agree among themselves (a moving occluder) never do
  for (int k = 0; k < 30; ++k)
    EXPECT_FALSE(gate.accept(rotationX(k % 2 ? 1.5 : 0.2))) << k;
}

TEST(EstimateGate, AMarginOfZeroAcceptsEveryEstimate) {
  EstimateGate gate({0.0, kD});
  for (double theta : {0.0, 3.0, -2.0, 0.5})
    EXPECT_TRUE(gate.accept(rotationX(theta)));
}
