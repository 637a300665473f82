#pragma once
/** \file view_geometry.hpp
 *  \brief The geometry between the current frame and the images of the path, as the stages and
 *  the laws use it: where a path image's points lie now, which tracks disagree, the depth ratios
 *  of points and the partial pose X = [t/d, theta u] to an image. Two implementations:
 *  HomographyViewGeometry (a planar path: the current collineations tG_i) and
 *  StructureViewGeometry (a path with local 3D structure: the current pose by robust PnP on the
 *  path's points); the controller picks one from the path.
 */
#include "vmserv/control/track_set.hpp"
#include "vmserv/types.hpp"

#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace vmserv {

/** \brief The current camera against path image i, as the laws need it. */
struct ViewToImage {
  Vector6 partialPose = Vector6::Zero(); ///< X = [t/d, theta u] of the current frame to image i
  Eigen::Vector3d planeNormal = Eigen::Vector3d(0.0, 0.0, 1.0); ///< n_t: the plane's unit normal in
                                                                ///< the current frame
  double distanceRatio = 1.0; ///< d_t / d_i: the current camera's distance to the plane over image i's
  /// a geometry that knows the points' depths: the centroid of image i's points in image i's frame
  /// over d_i (the reference point of the 2.5D final servo); empty on a planar path
  std::optional<Eigen::Vector3d> centroid;
};

/** \brief What an update of the geometry found. */
struct GeometryUpdate {
  int numDirect = 0;         ///< path images estimated from their own tracked points (0: failure)
  std::vector<char> outlier; ///< one flag a track: it disagrees with the estimated geometry
};

/** \brief The interface of the view geometry: one estimate a frame, then queries. */
class ViewGeometry {
public:
  virtual ~ViewGeometry() = default;

  /** \brief Forgets everything (the next frame starts a new motion). */
  virtual void reset() = 0;
  /** \brief The current frame is the initial image psi_0: the geometry is the path's own. */
  virtual void initializeAtStart() = 0;
  /** \brief Estimates the geometry of the path images from the tracks of the current frame. The
   *  images \p first ... \p last are the ones the law works on: the others may be derived from
   *  them rather than estimated. */
  virtual GeometryUpdate update(const TrackSet &tracks, int first, int last) = 0;

  /** \brief What update() changes, as save() keeps it. */
  class State {
  public:
    virtual ~State() = default;
  };
  /** \brief The state update() changes, so that an update can be tried and undone (restore());
   *  null when this geometry's updates cannot be undone (then none is tried). */
  virtual std::unique_ptr<State> save() const { return nullptr; }
  /** \brief Puts back the state \p saved by this geometry's save(). */
  virtual void restore(const State & /*saved*/) {}

  /** \brief Whether the geometry of image \p i to the current frame is known. */
  virtual bool known(int i) const = 0;
  /** \brief Whether it was estimated from image \p i's own points (else composed along the path). */
  virtual bool isDirect(int i) const = 0;
  /** \brief Where point \p row of path image \p i lies in the current frame [px]; false when it is
   *  not predictable (unknown geometry, or the point maps behind the camera). */
  virtual bool predict(int i, int row, Eigen::Vector2d &pixel) const = 0;
  /** \brief A homography mapping the pixels of path image \p i near its point \p row into the
   *  current frame, for guided matching of that point; empty when unknown. */
  virtual std::optional<Eigen::Matrix3d> localWarp(int i, int row) const = 0;
  /** \brief The view to image \p i; computed once a frame (later calls return the same). Empty,
   *  with the reason in \p why, when it cannot be determined. */
  virtual std::optional<ViewToImage> viewTo(int i, std::string &why) = 0;
  /** \brief Computes viewTo(\p i)'s answer ahead (alongside other work), with no effect until
   *  viewTo(i) asks it this frame; forgotten at the next update(). */
  virtual void prepareView(int /*i*/) {}
  /** \brief A homography of path image \p i's pixels into the current frame, for figures: tG_i on
   *  a planar path, that of image i's fronto-parallel plane at its median depth on a path with
   *  structure; empty when unknown or degenerate. */
  virtual std::optional<Eigen::Matrix3d> collineation(int i) const = 0;
  /** \brief cMi, path image \p i's camera in the current one (the path's scale), when the geometry
   *  knows the scene's depths; empty otherwise or when unknown. */
  virtual std::optional<Eigen::Matrix4d> pose(int /*i*/) const { return std::nullopt; }
  /** \brief Depth ratios rho_j = Z_j / d_i of the points \p ids at current-frame metric positions
   *  \p metric (N x 2), for the view to image \p i (viewTo(i) must have succeeded this frame).
   *  Throws InvalidInput when a depth is not positive. */
  virtual Eigen::VectorXd depthRatios(int i, const std::vector<long> &ids, const Points2 &metric) = 0;
};

} // namespace vmserv
