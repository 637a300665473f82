#include "vmserv/sim/scene3d_renderer.hpp"
#include "vmserv/sim/textured_scene.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>

namespace vmserv {

struct Scene3dRenderer::Texture {
  TextureCorners corners;            // outer corners, as given
  TexelFrame frame;                  // the plane's texel coordinates
  Eigen::Vector3d normal;            // unit, toward the side from which the texture is seen
  int stride = 0;                    // row length of the padded texture
  std::vector<unsigned char> padded; // the image with kPadTexels replicated texels on every side
  bool hidden = false;               // setTextureHidden(): neither drawn nor labelled

  /** Places the texture at \p cornersWorld (already checked). */
  void place(const TextureCorners &cornersWorld) {
    corners = cornersWorld;
    frame.tl = cornersWorld.row(0).transpose();
    const Eigen::Vector3d eu = (cornersWorld.row(1) - cornersWorld.row(0)).transpose() / frame.w;
    const Eigen::Vector3d ev = (cornersWorld.row(3) - cornersWorld.row(0)).transpose() / frame.h;
    frame.Eu = eu / eu.squaredNorm();
    frame.Ev = ev / ev.squaredNorm();
    normal = ev.cross(eu).normalized();
  }
};

/** The world rays of a view's pixels: pixel (j, i)'s is e0 + i ey + j ex (camera z component 1),
 *  from the camera's centre. Along a row, every dot product of it is affine in j. */
struct Scene3dRenderer::ViewRays {
  Eigen::Vector3d centre, e0, ex, ey;
};

/** Rows i0 .. i1 of a texture's projection, and where each row's centre line enters (lo) and
 *  leaves (hi) it; lo > hi on a row it does not cross. */
struct Scene3dRenderer::RowSpans {
  int i0 = 0, i1 = -1;
  std::vector<double> lo, hi;
};

namespace {

constexpr double kPlaneTolerance = 1e-9;
constexpr double kShapeTolerance = 1e-6;
constexpr double kNearDepth = 1e-6; // clipping distance of the projected outline (m)
constexpr float kSameDepth = 1e-5f; // relative inverse-depth difference taken as equal

void checkCorners(const TextureCorners &c) {
  requireFinite(c, "corners_world");
  const Eigen::Vector3d tl = c.row(0), tr = c.row(1), br = c.row(2), bl = c.row(3);
  const Eigen::Vector3d eu = tr - tl, ev = bl - tl;
  const double lu = eu.norm(), lv = ev.norm();
  if (!(lu > 0.0) || !(lv > 0.0))
    throw InvalidInput("corners_world: the texture has zero width or height");
  const double scale = std::max(lu, lv);
  if ((br - (tl + eu + ev)).norm() > kShapeTolerance * scale)
    throw InvalidInput("corners_world: the corners do not form a parallelogram "
                       "(expected the order top-left, top-right, bottom-right, bottom-left)");
  if (std::abs(eu.dot(ev)) > kShapeTolerance * lu * lv)
    throw InvalidInput("corners_world: the corners do not form a rectangle (edges not perpendicular)");
}

/** Lies on z = 0 and faces +z: what SceneRenderer accepts. */
bool onTheFloor(const TextureCorners &c) {
  for (int k = 0; k < 4; ++k)
    if (std::abs(c(k, 2)) > kPlaneTolerance)
      return false;
  const Eigen::Vector3d eu = c.row(1) - c.row(0), ev = c.row(3) - c.row(0);
  return ev.cross(eu).z() > 0.0;
}

using Polygon = std::vector<Eigen::Vector3d>;

/** The part of a convex polygon (camera frame) with z >= kNearDepth (Sutherland-Hodgman). */
Polygon clipNear(const Polygon &in) {
  Polygon out;
  for (std::size_t k = 0; k < in.size(); ++k) {
    const Eigen::Vector3d &a = in[k], &b = in[(k + 1) % in.size()];
    const bool aIn = a.z() >= kNearDepth, bIn = b.z() >= kNearDepth;
    if (aIn)
      out.push_back(a);
    if (aIn != bIn)
      out.push_back(a + (kNearDepth - a.z()) / (b.z() - a.z()) * (b - a));
  }
  return out;
}

// The outline of a texture (its outer corners, w x h texels) grown by one texel (its antialiased
// border), in the frame of a camera at \p centre with rotation \p R, clipped where it passes behind
// the camera, then projected. Empty when the texture lies entirely behind the camera.
std::vector<Eigen::Vector2d> projectedOutline(const TextureCorners &corners, double w, double h,
                                              const Eigen::Matrix3d &R, const Eigen::Vector3d &centre,
                                              const CameraIntrinsics &cam) {
  const Eigen::Vector3d du = (corners.row(1) - corners.row(0)).transpose() / w;
  const Eigen::Vector3d dv = (corners.row(3) - corners.row(0)).transpose() / h;
  Polygon outline;
  for (int q = 0; q < 4; ++q) {
    const double su = (q == 1 || q == 2) ? 1.0 : -1.0, sv = (q >= 2) ? 1.0 : -1.0;
    const Eigen::Vector3d P = corners.row(q).transpose() + su * du + sv * dv;
    outline.push_back(R.transpose() * (P - centre));
  }
  outline = clipNear(outline);
  std::vector<Eigen::Vector2d> poly;
  if (outline.size() < 3)
    return poly;
  for (const auto &X : outline)
    poly.emplace_back(cam.px * X.x() / X.z() + cam.u0, cam.py * X.y() / X.z() + cam.v0);
  return poly;
}

} // namespace

TextureCorners textureCornersFromPose(const Pose &wMt, double width, double height) {
  requireRigid(wMt, "wMt");
  if (!std::isfinite(width) || !(width > 0.0) || !std::isfinite(height) || !(height > 0.0)) {
    std::ostringstream os;
    os << "size: expected a finite positive width and height (m), got " << width << " x " << height;
    throw InvalidInput(os.str());
  }
  const double local[4][2] = {
      {-width / 2, height / 2}, {width / 2, height / 2}, {width / 2, -height / 2}, {-width / 2, -height / 2}};
  TextureCorners out;
  for (int k = 0; k < 4; ++k)
    out.row(k) = (wMt.topLeftCorner<3, 3>() * Eigen::Vector3d(local[k][0], local[k][1], 0.0) +
                  wMt.topRightCorner<3, 1>())
                     .transpose();
  return out;
}

Scene3dRenderer::Scene3dRenderer()
    : m_mutex(std::make_unique<std::mutex>()) {}
Scene3dRenderer::~Scene3dRenderer() = default;
Scene3dRenderer::Scene3dRenderer(Scene3dRenderer &&) noexcept = default;
Scene3dRenderer &Scene3dRenderer::operator=(Scene3dRenderer &&) noexcept = default;

void Scene3dRenderer::setBackground(std::uint8_t level) {
  std::lock_guard<std::mutex> lock(*m_mutex);
  m_background = level;
  m_planar.setBackground(level);
}

std::size_t Scene3dRenderer::addTexture(const vpImage<unsigned char> &image,
                                        const TextureCorners &cornersWorld) {
  if (image.getWidth() < 2 || image.getHeight() < 2) {
    std::ostringstream os;
    os << "image: a texture needs at least 2x2 texels, got " << image.getHeight() << "x" << image.getWidth();
    throw InvalidInput(os.str());
  }
  checkCorners(cornersWorld);
  const int w = static_cast<int>(image.getWidth()), h = static_cast<int>(image.getHeight()), p = kPadTexels;
  auto tex = std::make_unique<Texture>();
  tex->frame.w = w;
  tex->frame.h = h;
  tex->place(cornersWorld);
  tex->stride = w + 2 * p;
  tex->padded.resize(static_cast<std::size_t>(tex->stride) * (h + 2 * p));
  for (int i = 0; i < h + 2 * p; ++i) {
    const int si = std::clamp(i - p, 0, h - 1);
    for (int j = 0; j < tex->stride; ++j)
      tex->padded[static_cast<std::size_t>(i) * tex->stride + j] = image[si][std::clamp(j - p, 0, w - 1)];
  }

  std::lock_guard<std::mutex> lock(*m_mutex);
  if (m_planarCount == m_textures.size() && onTheFloor(cornersWorld)) {
    m_planar.addTexture(image, cornersWorld);
    ++m_planarCount;
  }
  m_textures.push_back(std::move(tex));
  return m_textures.size() - 1;
}

void Scene3dRenderer::setTextureCorners(std::size_t index, const TextureCorners &cornersWorld) {
  checkCorners(cornersWorld);
  std::lock_guard<std::mutex> lock(*m_mutex);
  textureCornersAt(m_textures, index); // throws on a bad index
  m_textures[index]->place(cornersWorld);
  m_moved = true;
}

void Scene3dRenderer::setTextureHidden(std::size_t index, bool hidden) {
  std::lock_guard<std::mutex> lock(*m_mutex);
  textureCornersAt(m_textures, index);
  Texture &tex = *m_textures[index];
  if (tex.hidden != hidden)
    m_hiddenCount = hidden ? m_hiddenCount + 1 : m_hiddenCount - 1;
  tex.hidden = hidden;
}

bool Scene3dRenderer::textureHidden(std::size_t index) const {
  std::lock_guard<std::mutex> lock(*m_mutex);
  textureCornersAt(m_textures, index);
  return m_textures[index]->hidden;
}

void Scene3dRenderer::setLighting(double gain, double bias, double gamma) {
  if (!std::isfinite(gain) || gain < 0.0 || !std::isfinite(bias) || !std::isfinite(gamma) || !(gamma > 0.0)) {
    std::ostringstream os;
    os << "lighting: expected a finite gain >= 0, a finite bias and a finite gamma > 0, got gain " << gain
       << ", bias " << bias << ", gamma " << gamma;
    throw InvalidInput(os.str());
  }
  std::lock_guard<std::mutex> lock(*m_mutex);
  for (int k = 0; k < 256; ++k)
    m_lighting[k] =
        static_cast<float>(std::clamp(255.0 * gain * std::pow(k / 255.0, gamma) + bias, 0.0, 255.0));
  m_lit = !(gain == 1.0 && bias == 0.0 && gamma == 1.0);
}

void Scene3dRenderer::setGradient(const Eigen::Vector3d &g) {
  requireFinite(g, "gradient");
  std::lock_guard<std::mutex> lock(*m_mutex);
  m_gradient = g;
  m_graded = !g.isZero(0.0);
}

const TextureCorners &Scene3dRenderer::textureCorners(std::size_t index) const {
  return textureCornersAt(m_textures, index);
}

vpImage<unsigned char> Scene3dRenderer::render(const Pose &wMc, const CameraIntrinsics &cam) const {
  return renderedImage(*this, wMc, cam);
}

void Scene3dRenderer::render(const Pose &wMc, const CameraIntrinsics &cam, vpImage<unsigned char> &out,
                             vpImage<int> *labels) const {
  cam.validate();
  const Pose M = fromVisp(toVisp(wMc, "wMc"));
  std::lock_guard<std::mutex> lock(*m_mutex);
  if (!isPlanar() || conditioned()) {
    renderDepthTested(M, cam, out, labels);
    return;
  }
  m_planar.render(wMc, cam, out);
  if (labels)
    renderDepthTested(M, cam, m_scratch, labels);
}

void Scene3dRenderer::renderDepthTested(const Pose &M, const CameraIntrinsics &cam,
                                        vpImage<unsigned char> &out, vpImage<int> *labels) const {
  const int W = cam.width, H = cam.height;
  if (out.getWidth() != static_cast<unsigned int>(W) || out.getHeight() != static_cast<unsigned int>(H))
    out.resize(static_cast<unsigned int>(H), static_cast<unsigned int>(W));
  out = m_background;
  if (labels) {
    if (labels->getWidth() != static_cast<unsigned int>(W) ||
        labels->getHeight() != static_cast<unsigned int>(H))
      labels->resize(static_cast<unsigned int>(H), static_cast<unsigned int>(W));
    *labels = -1;
  }
  m_inverseDepth.assign(static_cast<std::size_t>(W) * H, 0.0f);

  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  ViewRays rays;
  rays.centre = M.topRightCorner<3, 1>();
  rays.ex = R.col(0) / cam.px;
  rays.ey = R.col(1) / cam.py;
  rays.e0 = R.col(2) - cam.u0 * rays.ex - cam.v0 * rays.ey;
  RowSpans spans;
  spans.lo.resize(static_cast<std::size_t>(H));
  spans.hi.resize(static_cast<std::size_t>(H));
  for (std::size_t k = 0; k < m_textures.size(); ++k) {
    const Texture &tex = *m_textures[k];
    if (tex.hidden)
      continue;
    // Signed distance of the camera centre from the plane: its back (or its edge) faces us.
    const double dist = tex.normal.dot(rays.centre - tex.frame.tl);
    if (!(dist > kPlaneTolerance))
      continue;
    const std::vector<Eigen::Vector2d> poly =
        projectedOutline(tex.corners, tex.frame.w, tex.frame.h, R, rays.centre, cam);
    if (poly.empty() || !rowSpans(poly, H, spans))
      continue;
    drawTexture(tex, static_cast<int>(k), dist, rays, spans, W, out, labels);
  }
}

bool Scene3dRenderer::rowSpans(const std::vector<Eigen::Vector2d> &poly, int H, RowSpans &spans) {
  double vmin = 1e300, vmax = -1e300;
  for (const auto &x : poly)
    vmin = std::min(vmin, x.y()), vmax = std::max(vmax, x.y());
  const int i0 = static_cast<int>(std::max(0.0, std::floor(vmin) - 1.0));
  const int i1 = static_cast<int>(std::min(H - 1.0, std::ceil(vmax) + 1.0));
  spans.i0 = i0;
  spans.i1 = i1;
  if (i0 > i1)
    return false;
  // Where each row's centre line crosses the (convex) projected outline.
  for (int i = i0; i <= i1; ++i)
    spans.lo[i] = 1e300, spans.hi[i] = -1e300;
  for (std::size_t e = 0; e < poly.size(); ++e) {
    const Eigen::Vector2d &a = poly[e], &b = poly[(e + 1) % poly.size()];
    const double ya = std::min(a.y(), b.y()), yb = std::max(a.y(), b.y());
    const int r0 = static_cast<int>(std::max<double>(i0, std::ceil(ya - 1.0)));
    const int r1 = static_cast<int>(std::min<double>(i1, std::floor(yb + 1.0)));
    for (int i = r0; i <= r1; ++i) {
      const double y = std::clamp(static_cast<double>(i), ya, yb);
      const double x = (b.y() == a.y()) ? a.x() : a.x() + (y - a.y()) / (b.y() - a.y()) * (b.x() - a.x());
      const double xl = (b.y() == a.y()) ? std::min(a.x(), b.x()) : x;
      const double xr = (b.y() == a.y()) ? std::max(a.x(), b.x()) : x;
      spans.lo[i] = std::min(spans.lo[i], xl), spans.hi[i] = std::max(spans.hi[i], xr);
    }
  }
  return true;
}

void Scene3dRenderer::drawTexture(const Texture &tex, int label, double dist, const ViewRays &rays,
                                  const RowSpans &spans, int W, vpImage<unsigned char> &out,
                                  vpImage<int> *labels) const {
  const TexelFrame &f = tex.frame;
  const Eigen::Vector3d &centre = rays.centre, &ex = rays.ex;
  const double c0 = (centre - f.tl).dot(f.Eu) - 0.5, r0 = (centre - f.tl).dot(f.Ev) - 0.5;
  const double exn = ex.dot(tex.normal), exu = ex.dot(f.Eu), exv = ex.dot(f.Ev);
  const double invDist = 1.0 / dist;
  const unsigned char *texels = tex.padded.data();
  const int stride = tex.stride, p = kPadTexels;
  // The gradient's g.p at the pixel (j, i) is gc + lambda (gRow + j gx), p = centre + lambda ray.
  const bool lit = m_lit, graded = m_graded;
  const double gc = m_gradient.dot(centre), gx = m_gradient.dot(ex);
  for (int i = spans.i0; i <= spans.i1; ++i) {
    if (!(spans.lo[i] <= spans.hi[i]))
      continue;
    const int j0 = static_cast<int>(std::max(0.0, std::floor(spans.lo[i]) - 1.0));
    const int j1 = static_cast<int>(std::min(W - 1.0, std::ceil(spans.hi[i]) + 1.0));
    const Eigen::Vector3d rowRay = rays.e0 + i * rays.ey;
    const double rn = rowRay.dot(tex.normal), ru = rowRay.dot(f.Eu), rv = rowRay.dot(f.Ev);
    const double gRow = m_gradient.dot(rowRay);
    unsigned char *o = out[i];
    float *zb = m_inverseDepth.data() + static_cast<std::size_t>(i) * W;
    int *lab = labels ? (*labels)[i] : nullptr;
    for (int j = j0; j <= j1; ++j) {
      const double nd = rn + j * exn;
      if (!(nd < 0.0))
        continue; // the ray meets the plane behind the camera, or not at all
      const float invDepth = static_cast<float>(-nd * invDist);
      if (invDepth < zb[j] * (1.0f - kSameDepth))
        continue; // hidden by a nearer surface
      const double lambda = -dist / nd;
      const double c = c0 + lambda * (ru + j * exu), r = r0 + lambda * (rv + j * exv);
      const double a = texelCoverage(c, r, f.w, f.h);
      if (!(a > 0.0))
        continue;
      const double x = c + p, y = r + p; // in the padded texture, within [p - 1, w + p]
      const int xi = static_cast<int>(x), yi = static_cast<int>(y);
      const float ax = static_cast<float>(x - xi), ay = static_cast<float>(y - yi);
      const unsigned char *t0 = texels + static_cast<std::ptrdiff_t>(yi) * stride + xi, *t1 = t0 + stride;
      const float t00 = t0[0], t01 = t0[1], t10 = t1[0], t11 = t1[1];
      const float top = t00 + ax * (t01 - t00), bottom = t10 + ax * (t11 - t10);
      float value = top + ay * (bottom - top);
      if (lit) {
        const int l = std::min(static_cast<int>(value), 254);
        value = m_lighting[l] + (value - l) * (m_lighting[l + 1] - m_lighting[l]);
      }
      if (graded) {
        const double falloff = std::clamp(1.0 + gc + lambda * (gRow + j * gx), 0.2, 2.0);
        value = static_cast<float>(std::min(255.0, value * falloff));
      }
      if (a >= 1.0)
        o[j] = static_cast<unsigned char>(value + 0.5f);
      else
        o[j] = static_cast<unsigned char>(a * value + (1.0 - a) * o[j] + 0.5);
      if (a >= 0.5) {
        zb[j] = invDepth;
        if (lab)
          lab[j] = label;
      }
    }
  }
}

} // namespace vmserv
