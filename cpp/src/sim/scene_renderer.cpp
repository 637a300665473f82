#include "vmserv/sim/scene_renderer.hpp"
#include "vmserv/sim/textured_scene.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <visp3/core/vpCameraParameters.h>
#include <visp3/core/vpColVector.h>
#include <visp3/robot/vpImageSimulator.h>

namespace vmserv {

struct SceneRenderer::Texture {
  TextureCorners corners;       // outer corners, as given
  TextureCorners paddedCentres; // centres of the corner texels of the padded texture (ViSP's corners)
  TexelFrame frame;
  std::unique_ptr<vpImageSimulator> sim;
};

namespace {

constexpr double kPlaneTolerance = 1e-9;
constexpr double kShapeTolerance = 1e-6;
constexpr double kMaxCoordinate = 1e6;    // [m]
constexpr double kNearDepth = 1e-3;       // vpImageSimulator's near clipping distance (m)
constexpr double kMinVisibleDepth = 1e-2; // a texture whose corners are all nearer is skipped (m)

void checkCorners(const TextureCorners &c) {
  requireFinite(c, "corners_world");
  if (c.cwiseAbs().maxCoeff() > kMaxCoordinate) {
    std::ostringstream os;
    os << "corners_world: a coordinate of " << c.cwiseAbs().maxCoeff() << " m is beyond the "
       << kMaxCoordinate
       << " m the renderer draws (a view inside so large a texture would see one magnified texel)";
    throw InvalidInput(os.str());
  }
  for (int k = 0; k < 4; ++k)
    if (std::abs(c(k, 2)) > kPlaneTolerance) {
      std::ostringstream os;
      os << "corners_world: corner " << k << " has z = " << c(k, 2) << "; textures lie on the plane z = 0";
      throw InvalidInput(os.str());
    }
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
  // Face up and not mirrored: the image's x axis (eu) and its row axis (ev) turn clockwise seen
  // from above, i.e. (eu x ev) points down (-z).
  if (eu.cross(ev).z() > 0.0)
    throw InvalidInput(
        "corners_world: the corners are in mirrored order (counter-clockwise seen from above); "
        "give top-left, top-right, bottom-right, bottom-left of the image as seen from above");
}

} // namespace

SceneRenderer::SceneRenderer()
    : m_mutex(std::make_unique<std::mutex>()) {}
SceneRenderer::~SceneRenderer() = default;
SceneRenderer::SceneRenderer(SceneRenderer &&) noexcept = default;
SceneRenderer &SceneRenderer::operator=(SceneRenderer &&) noexcept = default;

std::size_t SceneRenderer::addTexture(const vpImage<unsigned char> &image,
                                      const TextureCorners &cornersWorld) {
  if (image.getWidth() < 2 || image.getHeight() < 2) {
    std::ostringstream os;
    os << "image: a texture needs at least 2x2 texels, got " << image.getHeight() << "x" << image.getWidth();
    throw InvalidInput(os.str());
  }
  checkCorners(cornersWorld);
  const unsigned int w = image.getWidth(), h = image.getHeight(), p = kPadTexels;
  const unsigned int W = w + 2 * p, H = h + 2 * p;

  // Padded texture: the image with its edge texels replicated kPadTexels times on every side, so
  // that interpolation near an edge does not mix in another level. What of it is drawn is decided
  // by the coverage computed in render().
  vpImage<unsigned char> padded(H, W);
  for (unsigned int i = 0; i < H; ++i) {
    const unsigned int si =
        std::min(h - 1, static_cast<unsigned int>(std::max(0, static_cast<int>(i) - static_cast<int>(p))));
    for (unsigned int j = 0; j < W; ++j) {
      const unsigned int sj =
          std::min(w - 1, static_cast<unsigned int>(std::max(0, static_cast<int>(j) - static_cast<int>(p))));
      padded[i][j] = image[si][sj];
    }
  }

  // Texel (r, c) of the image (0-based) has its centre at tl + (c + 0.5)/w eu + (r + 0.5)/h ev;
  // ViSP puts the corners it is given at the centres of the padded texture's corner texels.
  auto tex = std::make_unique<Texture>();
  tex->corners = cornersWorld;
  const Eigen::RowVector3d tl = cornersWorld.row(0);
  const Eigen::RowVector3d eu = (cornersWorld.row(1) - cornersWorld.row(0)) / static_cast<double>(w);
  const Eigen::RowVector3d ev = (cornersWorld.row(3) - cornersWorld.row(0)) / static_cast<double>(h);
  const double c0 = 0.5 - p, c1 = w + p - 0.5, r0 = 0.5 - p, r1 = h + p - 0.5;
  tex->paddedCentres.row(0) = tl + c0 * eu + r0 * ev;
  tex->paddedCentres.row(1) = tl + c1 * eu + r0 * ev;
  tex->paddedCentres.row(2) = tl + c1 * eu + r1 * ev;
  tex->paddedCentres.row(3) = tl + c0 * eu + r1 * ev;
  tex->frame.tl = tl.transpose();
  tex->frame.Eu = eu.transpose() / eu.squaredNorm();
  tex->frame.Ev = ev.transpose() / ev.squaredNorm();
  tex->frame.w = w;
  tex->frame.h = h;

  vpColVector X[4];
  for (int k = 0; k < 4; ++k) {
    X[k].resize(3);
    for (int d = 0; d < 3; ++d)
      X[k][d] = tex->paddedCentres(k, d);
  }
  tex->sim = std::make_unique<vpImageSimulator>(vpImageSimulator::GRAY_SCALED);
  tex->sim->setInterpolationType(vpImageSimulator::BILINEAR_INTERPOLATION);
  tex->sim->init(padded, X);
  std::lock_guard<std::mutex> lock(*m_mutex);
  m_textures.push_back(std::move(tex));
  return m_textures.size() - 1;
}

const TextureCorners &SceneRenderer::textureCorners(std::size_t index) const {
  return textureCornersAt(m_textures, index);
}

vpImage<unsigned char> SceneRenderer::render(const Pose &wMc, const CameraIntrinsics &cam) const {
  return renderedImage(*this, wMc, cam);
}

namespace {

/** Rows i0 .. i1 and columns j0 .. j1 of the image. */
struct PixelBox {
  int i0, i1, j0, j1;
};

// The pixels a texture (its padded texture's corner centres) may cover in a W x H view from cMw:
// the bounding box of its projection, or the whole image when a corner is behind the camera.
// False when nothing of it can be seen: entirely behind (or nearly in the plane of) the camera, or
// outside the image. vpImageSimulator would crash on the first (its near-clipped polygon is empty).
bool projectedBox(const TextureCorners &paddedCentres, const Pose &cMw, const CameraIntrinsics &cam,
                  PixelBox &box) {
  const int W = cam.width, H = cam.height;
  box = {0, H - 1, 0, W - 1};
  bool inFront = true;
  double zmax = -1e300, umin = 1e300, umax = -1e300, vmin = 1e300, vmax = -1e300;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d Xc =
        cMw.topLeftCorner<3, 3>() * paddedCentres.row(k).transpose() + cMw.topRightCorner<3, 1>();
    zmax = std::max(zmax, Xc.z());
    if (!(Xc.z() > kNearDepth)) {
      inFront = false;
      continue;
    }
    const double u = cam.px * Xc.x() / Xc.z() + cam.u0, v = cam.py * Xc.y() / Xc.z() + cam.v0;
    umin = std::min(umin, u), umax = std::max(umax, u), vmin = std::min(vmin, v), vmax = std::max(vmax, v);
  }
  if (!(zmax > kMinVisibleDepth))
    return false;
  if (inFront) {
    if (umax < -1.0 || vmax < -1.0 || umin > W || vmin > H)
      return false;
    // clamped before the cast: a corner far outside the image (1e300 px) is no int
    auto pixel = [](double x, int size) { return static_cast<int>(std::clamp(x, -2.0, size + 2.0)); };
    box.j0 = std::max(0, pixel(std::floor(umin), W) - 1);
    box.j1 = std::min(W - 1, pixel(std::ceil(umax), W) + 1);
    box.i0 = std::max(0, pixel(std::floor(vmin), H) - 1);
    box.i1 = std::min(H - 1, pixel(std::ceil(vmax), H) + 1);
  }
  return true;
}

// Composites the simulator's image \p drawn of a texture onto \p out over \p box, weighted by each
// pixel's coverage (texelCoverage) where the pixel's ray meets the floor, computed exactly from
// the ray. The camera at \p centre (above the floor), rotation \p R (camera in world).
void compositeCovered(const TexelFrame &frame, const Eigen::Vector3d &centre, const Eigen::Matrix3d &R,
                      const CameraIntrinsics &cam, const PixelBox &box, const vpImage<unsigned char> &drawn,
                      vpImage<unsigned char> &out) {
  const double c0 = (centre - frame.tl).dot(frame.Eu) - 0.5, r0 = (centre - frame.tl).dot(frame.Ev) - 0.5;
  const Eigen::Vector3d ex = R.col(0) / cam.px, ey = R.col(1) / cam.py;
  const Eigen::Vector3d e0 = R.col(2) - cam.u0 * ex - cam.v0 * ey; // ray of pixel (0, 0)
  // Along a row the ray d = e0 + i ey + j ex, hence its z and its dot products with Eu and Ev,
  // are affine in j.
  const double exz = ex.z(), exu = ex.dot(frame.Eu), exv = ex.dot(frame.Ev);
  const double cz = centre.z();
  for (int i = box.i0; i <= box.i1; ++i) {
    const unsigned char *s = drawn[i];
    unsigned char *o = out[i];
    const Eigen::Vector3d rowRay = e0 + i * ey;
    const double rz = rowRay.z(), ru = rowRay.dot(frame.Eu), rv = rowRay.dot(frame.Ev);
    for (int j = box.j0; j <= box.j1; ++j) {
      const double dz = rz + j * exz;
      if (!(dz < 0.0))
        continue; // the ray does not meet the plane in front of the camera
      const double lambda = -cz / dz;
      const double c = c0 + lambda * (ru + j * exu), r = r0 + lambda * (rv + j * exv);
      const double a = texelCoverage(c, r, frame.w, frame.h);
      if (a >= 1.0)
        o[j] = s[j];
      else if (a > 0.0)
        o[j] = static_cast<unsigned char>(a * s[j] + (1.0 - a) * o[j] + 0.5);
    }
  }
}

} // namespace

void SceneRenderer::render(const Pose &wMc, const CameraIntrinsics &cam, vpImage<unsigned char> &out) const {
  cam.validate();
  const vpHomogeneousMatrix wMcV = toVisp(wMc, "wMc");
  const vpHomogeneousMatrix cMw = wMcV.inverse();
  const Pose M = fromVisp(wMcV), cMwE = fromVisp(cMw);
  const int W = cam.width, H = cam.height;
  if (out.getWidth() != static_cast<unsigned int>(W) || out.getHeight() != static_cast<unsigned int>(H))
    out.resize(static_cast<unsigned int>(H), static_cast<unsigned int>(W));
  std::lock_guard<std::mutex> lock(*m_mutex);
  out = m_background;
  // Every texture faces up (+z): from below the plane none is seen.
  const Eigen::Vector3d centre = M.topRightCorner<3, 1>();
  if (!(centre.z() > 0.0))
    return;
  // One extra row and column: vpImageSimulator never writes the last row and column of its output.
  if (m_scratch.getWidth() != static_cast<unsigned int>(W + 1) ||
      m_scratch.getHeight() != static_cast<unsigned int>(H + 1))
    m_scratch.resize(static_cast<unsigned int>(H + 1), static_cast<unsigned int>(W + 1));
  const vpCameraParameters vcam(cam.px, cam.py, cam.u0, cam.v0);
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  for (const auto &tex : m_textures) {
    PixelBox box;
    if (!projectedBox(tex->paddedCentres, cMwE, cam, box))
      continue;
    // Where the simulator leaves a pixel unwritten, the composite then keeps what is there.
    for (int i = box.i0; i <= box.i1; ++i)
      std::copy(out[i] + box.j0, out[i] + box.j1 + 1, m_scratch[i] + box.j0);
    tex->sim->setCameraPosition(cMw);
    tex->sim->getImage(m_scratch, vcam);
    compositeCovered(tex->frame, centre, R, cam, box, m_scratch, out);
  }
}

} // namespace vmserv
