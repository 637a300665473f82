#include "vmserv/control/homography_view_geometry.hpp"

#include "vmserv/geometry/homography.hpp"

#include <algorithm>

namespace vmserv {

namespace {

constexpr double kSmallTranslation = 0.05; // |t/d| under which the normal found earlier is kept

// p ~ G (u, v, 1); false when the point maps to or behind infinity (a normalized, det > 0
// homography keeps w > 0 in front of the camera).
bool transfer(const Eigen::Matrix3d &G, double u, double v, Eigen::Vector2d &out) {
  const Eigen::Vector3d q = G * Eigen::Vector3d(u, v, 1.0);
  if (!(q.z() > 1e-12))
    return false;
  out = Eigen::Vector2d(q.x() / q.z(), q.y() / q.z());
  return true;
}

// RANSAC options of one estimate.
RansacOptions ransacOptions(const HomographyGeometryParams &p, std::uint32_t seed, int minInliers) {
  RansacOptions ro;
  ro.thresholdPx = p.ransacThresholdPx;
  ro.seed = seed;
  ro.minInliers = minInliers;
  ro.maxIterations = 500;
  return ro;
}

// What update() changes: the collineations, which are direct, which were decomposed this frame.
struct HomographyState final : ViewGeometry::State {
  std::vector<std::optional<Eigen::Matrix3d>> tG;
  std::vector<char> direct, viewed;
};

} // namespace

HomographyViewGeometry::HomographyViewGeometry(const ImagePathData &path,
                                               const HomographyGeometryParams &params)
    : m_path(path)
    , m_params(params) {
  reset();
}

void HomographyViewGeometry::reset() {
  const int n = m_path.numImages();
  m_tG.assign(n, std::nullopt);
  m_direct.assign(n, 0);
  m_motion.assign(n, std::nullopt);
  m_viewed.assign(n, 0);
  m_prepared.reset();
}

const Eigen::Matrix3d &HomographyViewGeometry::between(int i, int k) {
  const long long key = static_cast<long long>(i) * m_path.numImages() + k;
  auto it = m_between.find(key);
  if (it == m_between.end())
    it = m_between.emplace(key, m_path.between(i, k)).first;
  return it->second;
}

void HomographyViewGeometry::initializeAtStart() {
  for (int i = 0; i < m_path.numImages(); ++i) {
    m_tG[i] = between(0, i);
    m_direct[i] = (i == 0);
  }
  std::fill(m_viewed.begin(), m_viewed.end(), 0);
  m_prepared.reset();
}

bool HomographyViewGeometry::estimateDirect(int i, const TrackSet &tracks, Eigen::Matrix3d &G,
                                            std::vector<char> &outlier) {
  m_rows.clear();
  m_members.clear();
  for (std::size_t k = 0; k < tracks.size(); ++k) {
    const int r = m_path.rowOf(i, tracks.ids[k]);
    if (r >= 0) {
      m_rows.push_back(r);
      m_members.push_back(static_cast<int>(k));
    }
  }
  if (static_cast<int>(m_rows.size()) < m_params.nH)
    return false;
  const Eigen::Index n = static_cast<Eigen::Index>(m_rows.size());
  Points2 pb(n, 2), pa(n, 2);
  for (Eigen::Index k = 0; k < n; ++k) {
    pb.row(k) = m_path.image(i).pixels.row(m_rows[k]);
    pa(k, 0) = tracks.points[m_members[k]].x;
    pa(k, 1) = tracks.points[m_members[k]].y;
  }
  try {
    const HomographyFit fit = estimateHomography(
        pb, pa, ransacOptions(m_params, m_params.seed + 7919u * static_cast<std::uint32_t>(i), m_params.nH));
    const std::optional<Eigen::Matrix3d> usable = usableCollineation(fit.aGb);
    if (!usable)
      return false; // a degenerate estimate: as if there were none
    G = *usable;
    for (Eigen::Index k = 0; k < n; ++k)
      if (!fit.inliers[k])
        outlier[m_members[k]] = 1;
    return true;
  } catch (const InvalidInput &) {
    return false; // degenerate or no consensus for this image: it will be composed
  }
}

std::optional<Eigen::Matrix3d> HomographyViewGeometry::usableCollineation(const Eigen::Matrix3d &G) const {
  const CameraIntrinsics &cam = m_path.camera();
  try {
    const Eigen::Matrix3d out = normalizeCollineation(G);
    normalizeCollineation(cam.Kinv() * out * cam.K()); // the form the decomposition reads
    return out;
  } catch (const InvalidInput &) {
    return std::nullopt; // not finite, or singular in either form
  }
}

std::unique_ptr<ViewGeometry::State> HomographyViewGeometry::save() const {
  auto s = std::make_unique<HomographyState>();
  s->tG = m_tG;
  s->direct = m_direct;
  s->viewed = m_viewed;
  return s;
}

void HomographyViewGeometry::restore(const State &saved) {
  const auto &s = dynamic_cast<const HomographyState &>(saved);
  m_tG = s.tG;
  m_direct = s.direct;
  m_viewed = s.viewed;
  m_prepared.reset();
}

GeometryUpdate HomographyViewGeometry::update(const TrackSet &tracks, int first, int last) {
  const int N = m_path.last();
  first = std::clamp(first, 0, N);
  last = std::clamp(last, first, N);
  GeometryUpdate out;
  out.outlier.assign(tracks.size(), 0);
  std::fill(m_viewed.begin(), m_viewed.end(), 0);
  m_prepared.reset();
  std::vector<std::optional<Eigen::Matrix3d>> tG(N + 1);
  std::vector<char> direct(N + 1, 0);
  // direct where card(V_i) >= N_h: the images that matter first, the others only if none of them can be
  auto estimate = [&](int from, int to) {
    for (int i = from; i <= to; ++i) {
      Eigen::Matrix3d G;
      if (direct[i] || !estimateDirect(i, tracks, G, out.outlier))
        continue;
      tG[i] = G;
      direct[i] = 1;
      ++out.numDirect;
    }
  };
  estimate(first, last);
  if (out.numDirect == 0)
    estimate(0, N);
  if (out.numDirect == 0)
    out.numDirect = fallback(tracks, tG, direct, out.outlier);
  if (out.numDirect == 0)
    return out; // the previous collineations are kept
  // composed collineations (eq. 4): from the nearest direct one, preferring l < i
  for (int i = 0; i <= N; ++i) {
    if (direct[i])
      continue;
    int best = -1;
    for (int d = 1; d <= N && best < 0; ++d) {
      if (i - d >= 0 && direct[i - d])
        best = i - d;
      else if (i + d <= N && direct[i + d])
        best = i + d;
    }
    tG[i] = usableCollineation(*tG[best] * between(best, i)); // unknown when degenerate
  }
  m_tG = std::move(tG);
  m_direct = std::move(direct);
  return out;
}

// No image has N_h of its own points tracked: estimate tG_b for the image b with the most, from
// every track, each transferred into psi_b from the image it came from (eq. 4 applied to the
// measurements rather than to the collineations).
int HomographyViewGeometry::fallback(const TrackSet &tracks, std::vector<std::optional<Eigen::Matrix3d>> &tG,
                                     std::vector<char> &direct, std::vector<char> &outlier) {
  const int N = m_path.last();
  int b = 0, most = -1;
  for (int i = 0; i <= N; ++i) {
    int c = 0;
    for (long id : tracks.ids)
      c += m_path.rowOf(i, id) >= 0 ? 1 : 0;
    if (c > most) {
      most = c;
      b = i;
    }
  }
  std::vector<int> members;
  std::vector<Eigen::Vector2d> refs;
  for (std::size_t k = 0; k < tracks.size(); ++k) {
    const long id = tracks.ids[k];
    int src = m_path.rowOf(b, id) >= 0 ? b : -1;
    if (src < 0 && m_path.rowOf(tracks.sources[k], id) >= 0)
      src = tracks.sources[k];
    if (src < 0)
      continue;
    const int row = m_path.rowOf(src, id);
    const Points2 &px = m_path.image(src).pixels;
    Eigen::Vector2d q(px(row, 0), px(row, 1));
    if (src != b && !transfer(between(b, src), px(row, 0), px(row, 1), q))
      continue;
    members.push_back(static_cast<int>(k));
    refs.push_back(q);
  }
  if (static_cast<int>(members.size()) < m_params.minTracked)
    return 0;
  Points2 pb(members.size(), 2), pa(members.size(), 2);
  for (std::size_t k = 0; k < members.size(); ++k) {
    pb.row(k) = refs[k].transpose();
    pa(k, 0) = tracks.points[members[k]].x;
    pa(k, 1) = tracks.points[members[k]].y;
  }
  try {
    const HomographyFit fit =
        estimateHomography(pb, pa, ransacOptions(m_params, m_params.seed + 104729u, m_params.minTracked));
    tG[b] = usableCollineation(fit.aGb);
    if (!tG[b])
      return 0; // a degenerate estimate: as if there were none
    direct[b] = 1;
    for (std::size_t k = 0; k < members.size(); ++k)
      if (!fit.inliers[k])
        outlier[members[k]] = 1;
    return 1;
  } catch (const InvalidInput &) {
    return 0;
  }
}

bool HomographyViewGeometry::predict(int i, int row, Eigen::Vector2d &pixel) const {
  const std::optional<Eigen::Matrix3d> &G = m_tG.at(i);
  if (!G)
    return false;
  const Points2 &px = m_path.image(i).pixels;
  return transfer(*G, px(row, 0), px(row, 1), pixel);
}

std::optional<PlanarMotion> HomographyViewGeometry::solveMotion(int i, std::string &why) const {
  const CameraIntrinsics &cam = m_path.camera();
  const std::optional<PlanarMotion> &last = m_motion[i];
  DecompositionPrior prior;
  if (last)
    prior.previous = last;
  else
    prior.normal = Eigen::Vector3d(0.0, 0.0, 1.0);
  try {
    const Eigen::Matrix3d H = normalizeCollineation(cam.Kinv() * (*m_tG[i]) * cam.K());
    PlanarMotion m;
    try {
      m = decomposeCollineation(H, prior);
    } catch (const InvalidInput &) {
      // near the view (H close to a rotation) no general solution may pass the visibility test;
      // the normal found earlier still determines the motion
      if (!last)
        throw;
      m = decomposeWithNormal(H, last->n);
    }
    // Near the view (|t/d| small) the normal of the general decomposition is undetermined; the
    // plane's normal in frame i is a constant of the scene, so the one found earlier is kept.
    if (m.tOverD.norm() < kSmallTranslation)
      m = decomposeWithNormal(H, last ? last->n : Eigen::Vector3d(0.0, 0.0, 1.0));
    return m;
  } catch (const InvalidInput &e) {
    why = e.what();
    return std::nullopt;
  }
}

std::optional<PlanarMotion> HomographyViewGeometry::decompose(int i, std::string &why) {
  std::optional<PlanarMotion> m;
  if (m_prepared && m_prepared->image == i) {
    m = m_prepared->motion;
    if (!m)
      why = m_prepared->why;
    m_prepared.reset();
  } else {
    m = solveMotion(i, why);
  }
  if (m)
    m_motion[i] = m;
  return m;
}

void HomographyViewGeometry::prepareView(int i) {
  m_prepared.reset();
  if (i < 0 || i >= m_path.numImages() || !m_tG[i] || m_viewed[i])
    return;
  PreparedView p;
  p.image = i;
  try {
    p.motion = solveMotion(i, p.why);
  } catch (...) {
    return; // left to viewTo(), to fail there as it does
  }
  m_prepared = std::move(p);
}

std::optional<ViewToImage> HomographyViewGeometry::viewTo(int i, std::string &why) {
  if (!m_tG.at(i)) {
    why = "no collineation to image " + std::to_string(i);
    return std::nullopt;
  }
  if (!m_viewed[i]) {
    if (!decompose(i, why))
      return std::nullopt;
    m_viewed[i] = 1;
  }
  const PlanarMotion &m = *m_motion[i];
  ViewToImage v;
  v.partialPose = partialPose(m);
  v.planeNormal = m.R * m.n;
  v.distanceRatio = 1.0 + v.planeNormal.dot(m.tOverD);
  return v;
}

Eigen::VectorXd HomographyViewGeometry::depthRatios(int i, const std::vector<long> & /*ids*/,
                                                    const Points2 &metric) {
  if (!m_viewed.at(i) || !m_motion[i])
    throw InvalidInput("depth ratios: the view to image " + std::to_string(i) + " is not known this frame");
  return vmserv::depthRatios(*m_motion[i], metric);
}

} // namespace vmserv
