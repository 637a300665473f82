#pragma once
/** \file pose.hpp
 *  \brief Rigid poses aMb as 4x4 matrices: validation and conversion to and from ViSP.
 */
#include "vmserv/types.hpp"

#include <string>

#include <visp3/core/vpHomogeneousMatrix.h>

namespace vmserv {

/** \brief A rigid transform aMb = [R t; 0 0 0 1] (R a rotation, t in metres). */
using Pose = Eigen::Matrix4d;

/** \brief Largest deviation of a pose's rotation from orthonormality that requireRigid() accepts. */
constexpr double kRigidTolerance = 1e-6;

/** \brief Throws InvalidInput naming \p name unless \p R is finite, |R^T R - I| <=
 *  kRigidTolerance (entry-wise) and det R > 0: a rotation, not a reflection. */
void requireRotation(const Eigen::Matrix3d &R, const std::string &name);

/** \brief Throws InvalidInput naming \p name unless \p aMb is finite, its last row is [0 0 0 1],
 *  and its rotation block is a rotation (requireRotation()). */
void requireRigid(const Pose &aMb, const std::string &name);

/** \brief \p aMb with its rotation block projected onto SO(3) (nearest rotation, by SVD). */
Pose orthonormalized(const Pose &aMb);

/** \brief The ViSP matrix of a pose (rotation re-orthonormalized); validates with requireRigid(). */
vpHomogeneousMatrix toVisp(const Pose &aMb, const std::string &name = "pose");

/** \brief The 4x4 matrix of a ViSP pose. */
Pose fromVisp(const vpHomogeneousMatrix &aMb);

} // namespace vmserv
