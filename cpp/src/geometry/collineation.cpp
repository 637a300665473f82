#include "vmserv/geometry/collineation.hpp"

#include <cmath>
#include <limits>
#include <list>
#include <sstream>

#include <visp3/core/vpRotationMatrix.h>
#include <visp3/core/vpThetaUVector.h>
#include <visp3/core/vpTranslationVector.h>
#include <visp3/vision/vpHomography.h>

namespace vmserv {

Eigen::Matrix3d metricFromPixel(const Eigen::Matrix3d &G, const CameraIntrinsics &cam) {
  cam.validate();
  requireFinite(G, "homography G");
  return cam.Kinv() * G * cam.K();
}

Eigen::Matrix3d pixelFromMetric(const Eigen::Matrix3d &H, const CameraIntrinsics &cam) {
  cam.validate();
  requireFinite(H, "collineation H");
  return cam.K() * H * cam.Kinv();
}

Eigen::Matrix3d normalizeCollineation(const Eigen::Matrix3d &H) {
  requireFinite(H, "collineation H");
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H);
  const Eigen::Vector3d s = svd.singularValues();
  if (!(s(2) > 1e-12 * s(0)))
    throw InvalidInput("collineation H: singular matrix (rank < 3)");
  Eigen::Matrix3d out = H / s(1);
  if (out.determinant() < 0.0)
    out = -out;
  return out;
}

Eigen::Matrix3d composeChain(const std::vector<Eigen::Matrix3d> &chain) {
  Eigen::Matrix3d out = Eigen::Matrix3d::Identity();
  for (std::size_t i = 0; i < chain.size(); ++i) {
    requireFinite(chain[i], "collineation chain element " + std::to_string(i));
    out = normalizeCollineation(out * chain[i]);
  }
  return out;
}

Points2 transferPoints(const Eigen::Matrix3d &aHb, const Points2 &pointsB) {
  requireFinite(aHb, "collineation");
  requireFinite(pointsB, "points");
  // The sign of w tells whether the point lands in front: use the normalized (det > 0) form.
  const Eigen::Matrix3d H = normalizeCollineation(aHb);
  Points2 out(pointsB.rows(), 2);
  for (Eigen::Index i = 0; i < pointsB.rows(); ++i) {
    const Eigen::Vector3d q = H * Eigen::Vector3d(pointsB(i, 0), pointsB(i, 1), 1.0);
    if (!(std::abs(q.z()) > 1e-12)) {
      std::ostringstream os;
      os << "transfer: point " << i << " is mapped to infinity";
      throw InvalidInput(os.str());
    }
    out(i, 0) = q.x() / q.z();
    out(i, 1) = q.y() / q.z();
  }
  return out;
}

Eigen::Matrix3d collineationFromMotion(const PlanarMotion &m) {
  return m.R + m.tOverD * m.n.transpose();
}

namespace {

Eigen::Matrix3d toEigen(const vpRotationMatrix &R) {
  Eigen::Matrix3d out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      out(i, j) = R[i][j];
  return out;
}

bool inFrontOfBoth(const PlanarMotion &s, const Points2 &pointsB) {
  const Eigen::Vector3d na = s.R * s.n;
  const double num = 1.0 + na.dot(s.tOverD); // d_a / d_b
  if (!(num > 0.0))
    return false;
  for (Eigen::Index i = 0; i < pointsB.rows(); ++i) {
    const Eigen::Vector3d mb(pointsB(i, 0), pointsB(i, 1), 1.0);
    if (!(s.n.dot(mb) > 0.0))
      return false; // behind camera b
    const Eigen::Vector3d ma = collineationFromMotion(s) * mb;
    if (!(ma.z() > 0.0))
      return false; // behind camera a
  }
  return true;
}

double angleBetween(const Eigen::Vector3d &a, const Eigen::Vector3d &b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

} // namespace

std::vector<PlanarMotion> decomposeCollineationAll(const Eigen::Matrix3d &aHb, const Points2 &pointsB,
                                                   const std::vector<Eigen::Vector3d> &hintNormals) {
  const Eigen::Matrix3d H = normalizeCollineation(aHb);
  requireFinite(pointsB, "reference points");
  Points2 ref = pointsB;
  if (ref.rows() == 0) {
    ref.resize(1, 2);
    ref << 0.0, 0.0;
  }
  vpHomography vH;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      vH[i][j] = H(i, j);
  std::vector<PlanarMotion> candidates;
  auto add = [&](const vpRotationMatrix &R, const vpTranslationVector &t, const vpColVector &n) {
    PlanarMotion s;
    s.R = toEigen(R);
    s.tOverD = Eigen::Vector3d(t[0], t[1], t[2]);
    s.n = Eigen::Vector3d(n[0], n[1], n[2]);
    const double nn = s.n.norm();
    if (!(nn > 0.0) || !s.R.allFinite() || !s.tOverD.allFinite())
      return;
    s.n /= nn;
    candidates.push_back(s);
  };
  // ViSP's enumeration of the solutions that see the reference point...
  std::list<vpRotationMatrix> vR;
  std::list<vpTranslationVector> vT;
  std::list<vpColVector> vN;
  vpHomography::computeDisplacement(vH, ref(0, 0), ref(0, 1), vR, vT, vN);
  auto r = vR.begin();
  auto t = vT.begin();
  auto n = vN.begin();
  for (; r != vR.end() && t != vT.end() && n != vN.end(); ++r, ++t, ++n)
    add(*r, *t, *n);
  // ...is wrong near its special cases (two equal singular values); ViSP's normal-guided variant is
  // not, so it is asked too, with the hints and the six axis directions as guides.
  std::vector<Eigen::Vector3d> guides = hintNormals;
  for (int axis = 0; axis < 3; ++axis)
    for (double sign : {1.0, -1.0}) {
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      g(axis) = sign;
      guides.push_back(g);
    }
  for (const Eigen::Vector3d &g : guides) {
    vpColVector nd(3), nOut;
    nd[0] = g.x();
    nd[1] = g.y();
    nd[2] = g.z();
    vpRotationMatrix R;
    vpTranslationVector T;
    vpHomography::computeDisplacement(vH, nd, R, T, nOut);
    add(R, T, nOut);
  }
  std::vector<PlanarMotion> out;
  for (const PlanarMotion &s : candidates) {
    // Keep only the solutions that reproduce H and see the reference points from both cameras.
    if ((collineationFromMotion(s) - H).norm() > 1e-6 * std::max(1.0, H.norm()))
      continue;
    if (!inFrontOfBoth(s, ref))
      continue;
    bool dup = false;
    for (const PlanarMotion &o : out)
      dup = dup ||
            ((o.R - s.R).norm() < 1e-9 && (o.n - s.n).norm() < 1e-9 && (o.tOverD - s.tOverD).norm() < 1e-9);
    if (!dup)
      out.push_back(s);
  }
  // Pure rotation (t = 0): the normal is undefined; R = H.
  if (out.empty()) {
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(H);
    const Eigen::Vector3d sv = svd.singularValues();
    if (sv(0) - sv(2) < 1e-9) {
      PlanarMotion s;
      s.R = H;
      out.push_back(s);
    }
  }
  return out;
}

PlanarMotion decomposeCollineation(const Eigen::Matrix3d &aHb, const DecompositionPrior &prior) {
  if (prior.normal) {
    const double n = prior.normal->stableNorm();
    if (!(n > 0.0) || !std::isfinite(n) || !prior.normal->allFinite())
      throw InvalidInput("prior_normal: the plane normal must be finite and non-zero (it is a direction)");
  }
  std::vector<Eigen::Vector3d> hints;
  if (prior.normal)
    hints.push_back(prior.normal->normalized());
  if (prior.previous)
    hints.push_back(prior.previous->n);
  const std::vector<PlanarMotion> sols = decomposeCollineationAll(aHb, prior.pointsB, hints);
  if (sols.empty())
    throw InvalidInput("decomposition: no solution puts the plane in front of both cameras");
  if (sols.size() == 1)
    return sols.front();
  std::size_t best = 0;
  double bestCost = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < sols.size(); ++i) {
    double cost;
    if (prior.normal) {
      cost = angleBetween(sols[i].n, prior.normal->normalized());
    } else if (prior.previous) {
      const Eigen::Matrix3d dR = prior.previous->R.transpose() * sols[i].R;
      cost = thetaU(dR).norm() + angleBetween(sols[i].n, prior.previous->n);
    } else {
      cost = angleBetween(sols[i].n, Eigen::Vector3d(0.0, 0.0, 1.0));
    }
    if (cost < bestCost) {
      bestCost = cost;
      best = i;
    }
  }
  return sols[best];
}

PlanarMotion decomposeWithNormal(const Eigen::Matrix3d &aHb, const Eigen::Vector3d &nB) {
  const Eigen::Matrix3d H = normalizeCollineation(aHb);
  requireFinite(nB, "normal");
  if (!(nB.norm() > 0.0))
    throw InvalidInput("decomposition: the plane normal must be non-zero");
  const Eigen::Vector3d n = nB.normalized();
  // an orthonormal basis (u1, u2, n)
  const Eigen::Vector3d helper = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d u1 = n.cross(helper).normalized(), u2 = n.cross(u1);
  Eigen::Matrix3d B, A;
  B << u1, u2, n;
  const Eigen::Vector3d a = H * u1, b = H * u2; // R u = H u for directions u in the plane
  A << a, b, a.cross(b);
  // closest rotation R with R B = A (orthogonal Procrustes)
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(A * B.transpose(), Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  PlanarMotion m;
  m.R = svd.matrixU() * D * svd.matrixV().transpose();
  m.n = n;
  m.tOverD = H * n - m.R * n;
  return m;
}

Eigen::VectorXd depthRatios(const PlanarMotion &aMb, const Points2 &metricA) {
  requireFinite(metricA, "points");
  const Eigen::Vector3d na = aMb.R * aMb.n;
  const double num = 1.0 + na.dot(aMb.tOverD);
  Eigen::VectorXd rho(metricA.rows());
  for (Eigen::Index i = 0; i < metricA.rows(); ++i) {
    const double den = na.dot(Eigen::Vector3d(metricA(i, 0), metricA(i, 1), 1.0));
    const double r = num / den;
    if (!(den > 0.0) || !(num > 0.0) || !std::isfinite(r)) {
      std::ostringstream os;
      os << "depth ratio: point " << i
         << " has a non-positive depth (not on the plane in front of the camera)";
      throw InvalidInput(os.str());
    }
    rho(i) = r;
  }
  return rho;
}

Eigen::Vector3d thetaU(const Eigen::Matrix3d &R) {
  vpRotationMatrix vR;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      vR[i][j] = R(i, j);
  const vpThetaUVector tu(vR);
  return Eigen::Vector3d(tu[0], tu[1], tu[2]);
}

Vector6 partialPose(const PlanarMotion &aMb) {
  Vector6 X;
  X.head<3>() = -aMb.tOverD;
  X.tail<3>() = -thetaU(aMb.R);
  return X;
}

} // namespace vmserv
