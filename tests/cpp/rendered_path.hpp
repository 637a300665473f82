#pragma once
// A synthetic image path over a rendered textured plane, for the controller's closed loop: the
// path images are rendered views of a blurred-noise texture on z = 0 with their points (scene
// points projected) and the true collineations; a free-flying camera (ViSP's exponential map)
// follows the controller's twists on frames rendered at its pose.
#include "synthetic_path.hpp"

#include "vmserv/control/controller.hpp"
#include "vmserv/sim/scene_renderer.hpp"
#include "vmserv/sim/simulated_camera.hpp"

#include <opencv2/imgproc.hpp>

#include <functional>
#include <random>

namespace vmserv::test {

/** A texture of blurred uniform noise (KLT finds corners everywhere on it). */
inline vpImage<unsigned char> noiseTexture(unsigned int side, unsigned seed) {
  cv::Mat noise(static_cast<int>(side), static_cast<int>(side), CV_32F), grey;
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 1.5);
  cv::normalize(noise, noise, 0, 255, cv::NORM_MINMAX);
  noise.convertTo(grey, CV_8U);
  vpImage<unsigned char> out(side, side);
  for (unsigned int r = 0; r < side; ++r)
    for (unsigned int c = 0; c < side; ++c)
      out[r][c] = grey.at<unsigned char>(static_cast<int>(r), static_cast<int>(c));
  return out;
}

/** The textured square [-halfSize, halfSize]^2 of z = 0, its scene points and a path over it. */
struct RenderedPath {
  SceneRenderer renderer;
  SyntheticPath synthetic;

  /** \p points world points on the plane (inside the texture), \p views the path's cameras. */
  RenderedPath(const std::vector<Eigen::Vector3d> &points, const std::vector<vpHomogeneousMatrix> &views,
               double halfSize = 1.0)
      : synthetic(sceneOf(points), views) {
    TextureCorners corners;
    corners << -halfSize, halfSize, 0.0, halfSize, halfSize, 0.0, halfSize, -halfSize, 0.0, -halfSize,
        -halfSize, 0.0;
    renderer.addTexture(noiseTexture(1024, 3), corners);
    std::vector<PathImage> images;
    for (int i = 0; i < synthetic.path.numImages(); ++i) {
      PathImage im = synthetic.path.image(i);
      im.grey = render(views[static_cast<std::size_t>(i)]).clone();
      images.push_back(std::move(im));
    }
    std::vector<Eigen::Matrix3d> G;
    for (int i = 0; i + 1 < synthetic.path.numImages(); ++i)
      G.push_back(synthetic.path.consecutive(i));
    synthetic.path = ImagePathData(std::move(images), std::move(G), synthetic.scene.cam);
  }

  /** The grey frame of camera wMc (a view of the buffer: copy it to keep it). */
  cv::Mat render(const vpHomogeneousMatrix &wMc) {
    renderer.render(toEigen(wMc), synthetic.scene.cam, m_frame);
    return cv::Mat(static_cast<int>(m_frame.getHeight()), static_cast<int>(m_frame.getWidth()), CV_8UC1,
                   m_frame.bitmap);
  }

  const ImagePathData &path() const { return synthetic.path; }

private:
  static PlanarScene sceneOf(const std::vector<Eigen::Vector3d> &points) {
    PlanarScene s;
    s.points = points;
    return s;
  }
  vpImage<unsigned char> m_frame;
};

/** The scene points of a grid of \p n x \p n over [-half, half]^2, jittered by a fixed seed. */
inline std::vector<Eigen::Vector3d> jitteredGrid(int n, double half, unsigned seed) {
  std::mt19937 rng(seed);
  const double step = 2.0 * half / (n - 1);
  std::uniform_real_distribution<double> jitter(-0.3 * step, 0.3 * step);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      out.emplace_back(-half + i * step + jitter(rng), -half + j * step + jitter(rng), 0.0);
  return out;
}

/** What a closed loop ended with. */
struct LoopEnd {
  StepResult last;         ///< the last step's result
  vpHomogeneousMatrix wMc; ///< the camera where it ended
  int steps = 0;           ///< steps run
  bool allFinite = true;   ///< every twist finite
  bool stoppedZero = true; ///< every stopped step's twist zero
};

/** Whether a status ends the loop (anything but running and the final approach). */
inline bool stops(ControllerStatus s) {
  return s != ControllerStatus::Running && s != ControllerStatus::FinalApproach;
}

/** The controller's closed loop from camera \p start for at most \p maxSteps steps of dt: each
 *  frame rendered at the camera's pose (then passed through \p frameHook when given), the twist
 *  applied by the exponential map. Ends at the first stopping status. */
inline LoopEnd closedLoop(Controller &c, RenderedPath &scene, const vpHomogeneousMatrix &start, int maxSteps,
                          const std::function<void(int, cv::Mat &)> &frameHook = {}) {
  SimulatedCamera camera(toEigen(start));
  LoopEnd end;
  for (int k = 0; k < maxSteps; ++k) {
    cv::Mat frame = scene.render(toVisp(camera.pose()));
    if (frameHook) {
      frame = frame.clone();
      frameHook(k, frame);
    }
    end.last = c.step(frame.data, frame.cols, frame.rows, frame.step);
    end.steps = k + 1;
    end.allFinite = end.allFinite && end.last.twist.allFinite();
    if (stops(end.last.status)) {
      end.stoppedZero = end.stoppedZero && end.last.twist.isZero(0.0);
      break;
    }
    camera.applyTwist(end.last.twist, c.params().dt);
  }
  end.wMc = toVisp(camera.pose());
  return end;
}

} // namespace vmserv::test
