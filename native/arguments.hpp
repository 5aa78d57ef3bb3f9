// The argument checks the extension modules share (scenecut3d._native, _pcl_methods and _pcd): numpy
// arrays of the right dtype and shape, sizes, finite and positive numbers, each raising TypeError or
// ValueError naming the argument; and the plane bindings' common frame (planes_of).
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <climits>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "scenecut_native.hpp"

namespace scenecut::arguments {

namespace py = pybind11;

// Largest image accepted: PCL indexes points with int and its integral images with unsigned.
inline constexpr std::int64_t kMaxPixels = std::int64_t(1) << 28;

inline std::string shape_str(const py::array& a) {
  std::ostringstream s;
  s << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s << (i ? ", " : "") << a.shape(i);
  s << (a.ndim() == 1 ? ",)" : ")");
  return s.str();
}

// `obj` as a numpy array of dtype T with the given shape (-1: any extent). Raises TypeError if it is not a
// numpy array of dtype T, ValueError if the shape differs.
template <typename T>
inline py::array checked(const py::object& obj, const char* name, const std::vector<py::ssize_t>& shape,
                  const char* shape_text) {
  const std::string dtype_name = py::str(py::dtype::of<T>()).cast<std::string>();
  if (!py::isinstance<py::array>(obj))
    throw py::type_error(std::string(name) + " must be a numpy " + dtype_name + " array of shape " + shape_text +
                         ", got " + std::string(py::str(py::type::of(obj).attr("__name__"))));
  py::array a = py::reinterpret_borrow<py::array>(obj);
  if (!a.dtype().equal(py::dtype::of<T>()))
    throw py::type_error(std::string(name) + " must have dtype " + dtype_name + ", got " +
                         std::string(py::str(a.dtype())));
  bool ok = a.ndim() == static_cast<py::ssize_t>(shape.size());
  for (std::size_t i = 0; ok && i < shape.size(); ++i) ok = shape[i] < 0 || a.shape(i) == shape[i];
  if (!ok)
    throw py::value_error(std::string(name) + " must have shape " + shape_text + ", got " + shape_str(a));
  return a;
}

// `obj` as a C-contiguous array of dtype T with the given shape (checked()).
template <typename T>
inline py::array_t<T, py::array::c_style> require(const py::object& obj, const char* name,
                                          const std::vector<py::ssize_t>& shape, const char* shape_text) {
  py::array a = checked<T>(obj, name, shape, shape_text);
  // Before any copy: a broadcast view can describe far more pixels than memory holds.
  if (a.ndim() >= 2 && static_cast<std::int64_t>(a.shape(0)) * a.shape(1) > kMaxPixels)
    throw py::value_error(std::string(name) + " has " + std::to_string(a.shape(0) * a.shape(1)) + " pixels; at most " +
                          std::to_string(kMaxPixels) + " (2**28) are supported");
  // No copy when already C-contiguous (the common case); a contiguous copy otherwise.
  auto contiguous = py::array_t<T, py::array::c_style>::ensure(a);
  if (!contiguous) throw std::runtime_error(std::string("cannot make a C-contiguous copy of ") + name);
  return contiguous;
}

// `obj` as an array the caller writes into (checked()): C-contiguous and writable, never a copy, whose
// writes would be lost.
template <typename T>
inline py::array_t<T, py::array::c_style> require_buffer(const py::object& obj, const char* name,
                                                 const std::vector<py::ssize_t>& shape, const char* shape_text) {
  py::array a = checked<T>(obj, name, shape, shape_text);
  if (!(a.flags() & py::array::c_style) || !a.writeable())
    throw py::value_error(std::string(name) + " must be a writable C-contiguous array (it is written in place)");
  return py::reinterpret_borrow<py::array_t<T, py::array::c_style>>(a);
}

struct ImageSize {
  int height, width;
  std::size_t pixels() const { return static_cast<std::size_t>(height) * static_cast<std::size_t>(width); }
};

// (H, W) of an array that require() accepted (so H·W <= kMaxPixels), at least min_side on each side.
inline ImageSize image_size(const py::array& xyz, const char* name, int min_side) {
  const std::int64_t h = xyz.shape(0), w = xyz.shape(1);
  if (h < min_side || w < min_side)
    throw py::value_error(std::string(name) + " must be at least " + std::to_string(min_side) + "x" +
                          std::to_string(min_side) + " pixels, got shape " + shape_str(xyz));
  return {static_cast<int>(h), static_cast<int>(w)};
}

inline void same_size(const py::array& a, const char* name, const ImageSize& size, const char* ref, const char* text) {
  if (a.shape(0) != size.height || a.shape(1) != size.width)
    throw py::value_error(std::string(name) + " must have shape " + text + " with (H, W) = (" +
                          std::to_string(size.height) + ", " + std::to_string(size.width) + ") as " + ref +
                          ", got " + shape_str(a));
}

inline double finite(double value, const char* name) {
  if (!std::isfinite(value)) throw py::value_error(std::string(name) + " must be finite, got " + std::to_string(value));
  return value;
}
inline double positive(double value, const char* name) {
  finite(value, name);
  if (value <= 0) throw py::value_error(std::string(name) + " must be positive, got " + std::to_string(value));
  return value;
}
inline double non_negative(double value, const char* name) {
  finite(value, name);
  if (value < 0) throw py::value_error(std::string(name) + " must be >= 0, got " + std::to_string(value));
  return value;
}

inline unsigned as_unsigned(std::int64_t value, const char* name) {
  if (value < 0 || value > static_cast<std::int64_t>(UINT_MAX))
    throw py::value_error(std::string(name) + " must be in [0, " + std::to_string(UINT_MAX) + "], got " +
                          std::to_string(value));
  return static_cast<unsigned>(value);
}

// The parameters of PCL's organized multi-plane segmentation, checked.
inline scenecut::PlaneParams plane_params(std::int64_t min_inliers, double angular_threshold_deg,
                                          double distance_threshold, double max_curvature) {
  scenecut::PlaneParams params;
  params.min_inliers = as_unsigned(min_inliers, "min_inliers");
  params.angular_threshold_deg = positive(angular_threshold_deg, "angular_threshold_deg");
  if (angular_threshold_deg > 180) throw py::value_error("angular_threshold_deg must be at most 180");
  params.distance_threshold = positive(distance_threshold, "distance_threshold");
  params.max_curvature = non_negative(max_curvature, "max_curvature");
  return params;
}

// The (H, W, 3) points and normals checked, then run(cloud, normal_cloud, labels) with the GIL released,
// which writes the (H, W) int32 labels and returns the planes: (labels, planes float64 (P, 4)).
template <typename Run>
py::tuple planes_of(const py::object& xyz_obj, const py::object& normals_obj, Run run) {
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  auto normals = require<float>(normals_obj, "normals", {-1, -1, 3}, "(H, W, 3)");
  const ImageSize size = image_size(xyz, "xyz", 2);
  same_size(normals, "normals", size, "xyz", "(H, W, 3)");
  py::array_t<std::int32_t> labels({static_cast<py::ssize_t>(size.height), static_cast<py::ssize_t>(size.width)});
  std::int32_t* plabels = labels.mutable_data();
  const float* pxyz = xyz.data();
  const float* pnormals = normals.data();
  std::vector<std::array<double, 4>> planes;
  {
    py::gil_scoped_release release;
    auto cloud = scenecut::make_xyz_cloud(pxyz, size.height, size.width);
    auto normal_cloud = scenecut::make_normal_cloud(pnormals, size.height, size.width);
    planes = run(cloud, normal_cloud, plabels);
  }
  py::array_t<double> equations({static_cast<py::ssize_t>(planes.size()), py::ssize_t(4)});
  double* p = equations.mutable_data();
  for (std::size_t i = 0; i < planes.size(); ++i)
    for (int k = 0; k < 4; ++k) p[4 * i + k] = planes[i][k];
  return py::make_tuple(labels, equations);
}

}  // namespace scenecut::arguments
