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
  // Texel coordinates of a plane point P: column c = (P - tl).Eu - 1/2, row r = (P - tl).Ev - 1/2,
  // so that texel (r, c) of the image has its centre at integer (r, c).
  Eigen::Vector3d tl, Eu, Ev;
  double w = 0.0, h = 0.0; // texels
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
  tex->tl = tl.transpose();
  tex->Eu = eu.transpose() / eu.squaredNorm();
  tex->Ev = ev.transpose() / ev.squaredNorm();
  tex->w = w;
  tex->h = h;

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
    // Region of interest: the bounding box of the padded texture's projection, or the whole image
    // when a corner is behind the camera.
    int i0 = 0, i1 = H - 1, j0 = 0, j1 = W - 1;
    bool inFront = true;
    double zmax = -1e300, umin = 1e300, umax = -1e300, vmin = 1e300, vmax = -1e300;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d Xc =
          cMwE.topLeftCorner<3, 3>() * tex->paddedCentres.row(k).transpose() + cMwE.topRightCorner<3, 1>();
      zmax = std::max(zmax, Xc.z());
      if (!(Xc.z() > kNearDepth)) {
        inFront = false;
        continue;
      }
      const double u = cam.px * Xc.x() / Xc.z() + cam.u0, v = cam.py * Xc.y() / Xc.z() + cam.v0;
      umin = std::min(umin, u), umax = std::max(umax, u), vmin = std::min(vmin, v), vmax = std::max(vmax, v);
    }
    // Entirely behind (or nearly in the plane of) the camera: nothing to draw. vpImageSimulator
    // would crash here (its near-clipped polygon is empty).
    if (!(zmax > kMinVisibleDepth))
      continue;
    if (inFront) {
      if (umax < -1.0 || vmax < -1.0 || umin > W || vmin > H)
        continue;
      // clamped before the cast: a corner far outside the image (1e300 px) is no int
      auto pixel = [](double x, int size) { return static_cast<int>(std::clamp(x, -2.0, size + 2.0)); };
      j0 = std::max(0, pixel(std::floor(umin), W) - 1);
      j1 = std::min(W - 1, pixel(std::ceil(umax), W) + 1);
      i0 = std::max(0, pixel(std::floor(vmin), H) - 1);
      i1 = std::min(H - 1, pixel(std::ceil(vmax), H) + 1);
    }
    // Where the simulator leaves a pixel unwritten, the composite below then keeps what is there.
    for (int i = i0; i <= i1; ++i)
      std::copy(out[i] + j0, out[i] + j1 + 1, m_scratch[i] + j0);

    tex->sim->setCameraPosition(cMw);
    tex->sim->getImage(m_scratch, vcam);

    // Coverage of each pixel: the bilinear interpolation of "1 on the image's texels, 0 on the
    // padding" at the point where the pixel's ray meets the plane, computed exactly from the ray.
    const double c0 = (centre - tex->tl).dot(tex->Eu) - 0.5, r0 = (centre - tex->tl).dot(tex->Ev) - 0.5;
    const Eigen::Vector3d ex = R.col(0) / cam.px, ey = R.col(1) / cam.py;
    const Eigen::Vector3d e0 = R.col(2) - cam.u0 * ex - cam.v0 * ey; // ray of pixel (0, 0)
    // Along a row the ray d = e0 + i ey + j ex, hence its z and its dot products with Eu and Ev,
    // are affine in j.
    const double exz = ex.z(), exu = ex.dot(tex->Eu), exv = ex.dot(tex->Ev);
    const double w = tex->w, h = tex->h, cz = centre.z();
    for (int i = i0; i <= i1; ++i) {
      const unsigned char *s = m_scratch[i];
      unsigned char *o = out[i];
      const Eigen::Vector3d rowRay = e0 + i * ey;
      const double rz = rowRay.z(), ru = rowRay.dot(tex->Eu), rv = rowRay.dot(tex->Ev);
      for (int j = j0; j <= j1; ++j) {
        const double dz = rz + j * exz;
        if (!(dz < 0.0))
          continue; // the ray does not meet the plane in front of the camera
        const double lambda = -cz / dz;
        const double c = c0 + lambda * (ru + j * exu), r = r0 + lambda * (rv + j * exv);
        const double fc = std::min(std::clamp(c + 1.0, 0.0, 1.0), std::clamp(w - c, 0.0, 1.0));
        const double fr = std::min(std::clamp(r + 1.0, 0.0, 1.0), std::clamp(h - r, 0.0, 1.0));
        const double a = fc * fr;
        if (a >= 1.0)
          o[j] = s[j];
        else if (a > 0.0)
          o[j] = static_cast<unsigned char>(a * s[j] + (1.0 - a) * o[j] + 0.5);
      }
    }
  }
}

} // namespace vmserv
