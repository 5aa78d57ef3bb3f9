// scenecut3d._pcd: PCD files through PCL's PCDReader and PCDWriter, in a module of their own so that
// the segmentation core (scenecut3d._native) does not load PCL's I/O library and the VTK, OpenNI and
// USB libraries that it links. The conventions of bindings.cpp: arguments checked here, the GIL
// released for the file work.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <pcl/PCLPointField.h>

#include "arguments.hpp"
#include "scenecut_native.hpp"

namespace py = pybind11;
using namespace scenecut::arguments;

namespace {

// numpy type code of a PCLPointField datatype ("" if unknown).
std::string numpy_format(std::uint8_t datatype) {
  switch (datatype) {
    case pcl::PCLPointField::INT8: return "i1";
    case pcl::PCLPointField::UINT8: return "u1";
    case pcl::PCLPointField::INT16: return "i2";
    case pcl::PCLPointField::UINT16: return "u2";
    case pcl::PCLPointField::INT32: return "i4";
    case pcl::PCLPointField::UINT32: return "u4";
    case pcl::PCLPointField::INT64: return "i8";
    case pcl::PCLPointField::UINT64: return "u8";
    case pcl::PCLPointField::FLOAT32: return "f4";
    case pcl::PCLPointField::FLOAT64: return "f8";
    case pcl::PCLPointField::BOOL: return "?";
    default: return "";
  }
}

py::dict read_pcd(const std::string& path) {
  scenecut::PCDFile file;
  {
    py::gil_scoped_release release;
    file = scenecut::read_pcd(path);
  }
  const pcl::PCLPointCloud2& cloud = file.cloud;
  py::list fields;
  for (const auto& f : cloud.fields)
    fields.append(py::make_tuple(f.name, f.offset, numpy_format(f.datatype), f.count));
  // The points stay in PCL's buffer, handed to numpy without a copy.
  auto* data = new std::vector<std::uint8_t>(std::move(file.cloud.data));
  py::capsule owner(data, [](void* p) { delete static_cast<std::vector<std::uint8_t>*>(p); });
  py::array_t<std::uint8_t> bytes({static_cast<py::ssize_t>(data->size())}, {py::ssize_t(1)}, data->data(), owner);
  py::dict out;
  out["width"] = file.cloud.width;
  out["height"] = file.cloud.height;
  out["point_step"] = file.cloud.point_step;
  out["row_step"] = file.cloud.row_step;
  out["is_bigendian"] = static_cast<bool>(file.cloud.is_bigendian);
  out["is_dense"] = static_cast<bool>(file.cloud.is_dense);
  out["fields"] = fields;
  out["data"] = bytes;
  out["origin"] = py::make_tuple(file.origin[0], file.origin[1], file.origin[2], file.origin[3]);
  out["orientation"] = py::make_tuple(file.orientation[0], file.orientation[1], file.orientation[2], file.orientation[3]);
  return out;
}

void write_pcd_xyzrgbl(const std::string& path, const py::object& xyz_obj, const py::object& rgb_obj,
                       const py::object& labels_obj, bool compressed, const std::array<double, 3>& origin,
                       const std::array<double, 4>& orientation) {
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  auto rgb = require<std::uint8_t>(rgb_obj, "rgb", {-1, -1, 3}, "(H, W, 3)");
  auto labels = require<std::uint32_t>(labels_obj, "labels", {-1, -1}, "(H, W)");
  const ImageSize size = image_size(xyz, "xyz", 1);
  same_size(rgb, "rgb", size, "xyz", "(H, W, 3)");
  same_size(labels, "labels", size, "xyz", "(H, W)");
  float viewpoint_origin[3], viewpoint_orientation[4];
  double norm = 0;
  for (int k = 0; k < 4; ++k) norm += orientation[k] * orientation[k];
  if (!(std::fabs(std::sqrt(norm) - 1) < 1e-3))
    throw py::value_error("orientation must be a unit quaternion (w, x, y, z), got norm " + std::to_string(std::sqrt(norm)));
  for (int k = 0; k < 3; ++k) viewpoint_origin[k] = static_cast<float>(finite(origin[k], "origin"));
  for (int k = 0; k < 4; ++k) viewpoint_orientation[k] = static_cast<float>(orientation[k]);
  const float* pxyz = xyz.data();
  const std::uint8_t* prgb = rgb.data();
  const std::uint32_t* plabels = labels.data();
  scenecut::WriteError error;
  {
    py::gil_scoped_release release;
    error = scenecut::write_xyzrgbl_pcd(path, pxyz, prgb, plabels, size.height, size.width, compressed, viewpoint_origin,
                                        viewpoint_orientation);
  }
  // OSError(errno, strerror) as Python's own file errors, else PCL's message.
  if (error.error_number) {
    PyErr_SetObject(PyExc_OSError, py::make_tuple(error.error_number, std::strerror(error.error_number)).ptr());
    throw py::error_already_set();
  }
  if (!error.message.empty()) {
    PyErr_SetString(PyExc_OSError, error.message.c_str());
    throw py::error_already_set();
  }
}

} // namespace

PYBIND11_MODULE(_pcd, m) {
  m.doc() = "scenecut3d PCD files: PCL's PCDReader and PCDWriter. The GIL is released during the file work.";
  m.def("read_pcd", &read_pcd, py::arg("path"),
        "Read a PCD file with PCL's PCDReader (ascii, binary, binary_compressed; any fields). Returns a dict:\n"
        "width, height, point_step, row_step, is_bigendian, is_dense, fields [(name, offset, numpy type code, count)],\n"
        "data (uint8 array of height*width*point_step bytes), origin (x, y, z, 0) and orientation (w, x, y, z), the\n"
        "VIEWPOINT. ValueError when PCL cannot read the file.");
  m.def("write_pcd_xyzrgbl", &write_pcd_xyzrgbl, py::arg("path"), py::arg("xyz"), py::arg("rgb"), py::arg("labels"),
        py::arg("compressed") = true, py::arg("origin") = std::array<double, 3>{0, 0, 0},
        py::arg("orientation") = std::array<double, 4>{1, 0, 0, 0},
        "Write an organized pcl::PointXYZRGBL cloud with PCL's PCDWriter (binary_compressed, or binary): xyz float32\n"
        "(H, W, 3), non-finite points written as NaN; rgb uint8 (H, W, 3); labels uint32 (H, W); origin (x, y, z) and\n"
        "orientation (unit quaternion w, x, y, z): the VIEWPOINT, the sensor's pose in the cloud's frame. OSError on failure.");
}
