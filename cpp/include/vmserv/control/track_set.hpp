#pragma once
/** \file track_set.hpp
 *  \brief The tracked points of the current frame: global id, pixel position and the path image
 *  each one was reprojected from, in parallel arrays.
 */
#include <opencv2/core.hpp>

#include <cstddef>
#include <vector>

namespace vmserv {

/** \brief The tracks of the current frame (one entry a track, the arrays in step). */
struct TrackSet {
  std::vector<long> ids;           ///< global point ids
  std::vector<cv::Point2f> points; ///< pixel positions in the current frame
  std::vector<int> sources;        ///< the path image each track was reprojected from

  std::size_t size() const { return ids.size(); }
  void clear() {
    ids.clear();
    points.clear();
    sources.clear();
  }
  void add(long id, cv::Point2f point, int source) {
    ids.push_back(id);
    points.push_back(point);
    sources.push_back(source);
  }
  /** \brief Removes the tracks k for which drop(k) holds, keeping the order; returns how many. */
  template <class Drop> int removeIf(Drop drop) {
    std::size_t kept = 0;
    for (std::size_t k = 0; k < ids.size(); ++k) {
      if (drop(k))
        continue;
      ids[kept] = ids[k];
      points[kept] = points[k];
      sources[kept] = sources[k];
      ++kept;
    }
    const int removed = static_cast<int>(ids.size() - kept);
    ids.resize(kept);
    points.resize(kept);
    sources.resize(kept);
    return removed;
  }
};

} // namespace vmserv
