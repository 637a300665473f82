#pragma once
// Checked conversions between numpy grey images (H x W uint8) and ViSP images. Failures are
// vmserv::InvalidInput (Python ValueError) naming the argument.
#include "convert.hpp"

#include <opencv2/core.hpp>
#include <visp3/core/vpImage.h>

#include <cstring>
#include <string>

namespace vmserv::bind {

/** The H x W uint8 array \p obj, C-contiguous (copied only if it was not); InvalidInput naming
 *  \p name otherwise. */
inline py::array_t<std::uint8_t, py::array::c_style> checkedGreyArray(const py::handle &obj,
                                                                      const std::string &name) {
  py::array a = toArray(obj, name, "an (H, W) uint8 array");
  if (a.ndim() != 2)
    throw InvalidInput(name + ": expected a grey image of shape (H, W), got shape " + shapeString(a));
  // equal(), not is(): an unpickled or re-created uint8 dtype is another object of the same type
  if (!a.dtype().equal(py::dtype::of<std::uint8_t>()))
    throw InvalidInput(name + ": expected dtype uint8, got dtype '" + std::string(py::str(a.dtype())) + "'");
  return py::array_t<std::uint8_t, py::array::c_style>::ensure(a);
}

/** An H x W uint8 array (any strides) copied into a ViSP grey image. */
inline vpImage<unsigned char> toGreyImage(const py::handle &obj, const std::string &name) {
  const auto c = checkedGreyArray(obj, name);
  const auto h = static_cast<unsigned int>(c.shape(0)), w = static_cast<unsigned int>(c.shape(1));
  vpImage<unsigned char> out(h, w);
  if (h * w > 0)
    std::memcpy(out.bitmap, c.data(), static_cast<std::size_t>(h) * w);
  return out;
}

/** An H x W uint8 array copied into a CV_8UC1 matrix. */
inline cv::Mat toGreyMat(const py::handle &obj, const std::string &name) {
  const auto c = checkedGreyArray(obj, name);
  return cv::Mat(static_cast<int>(c.shape(0)), static_cast<int>(c.shape(1)), CV_8UC1,
                 const_cast<std::uint8_t *>(c.data()))
      .clone();
}

/** A ViSP grey image copied into a new C-contiguous H x W uint8 array. */
inline py::array_t<std::uint8_t> fromGreyImage(const vpImage<unsigned char> &img) {
  py::array_t<std::uint8_t> out(
      {static_cast<py::ssize_t>(img.getHeight()), static_cast<py::ssize_t>(img.getWidth())});
  if (img.getSize() > 0)
    std::memcpy(out.mutable_data(), img.bitmap, img.getSize());
  return out;
}

} // namespace vmserv::bind
