// Input conversion to PCL clouds: organized float32 arrays to pcl::PointCloud, invalid points NaN.
#include "scenecut_native.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace scenecut {

namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

inline bool finite3(const float* p) {
  return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
}

// PCL's organized plane and cluster code overflows float32 on coordinates near its limit (a point at
// y = 3.4e38 made OrganizedMultiPlaneSegmentation allocate without bound): farther is invalid.
constexpr float kMaxCoordinate = 1e6f;  // metres

inline bool usable3(const float* p) {
  return finite3(p) && std::fabs(p[0]) <= kMaxCoordinate && std::fabs(p[1]) <= kMaxCoordinate &&
         std::fabs(p[2]) <= kMaxCoordinate;
}
} // namespace

XYZCloud::Ptr make_xyz_cloud(const float* xyz, int height, int width) {
  XYZCloud::Ptr cloud(new XYZCloud(static_cast<std::uint32_t>(width), static_cast<std::uint32_t>(height)));
  cloud->is_dense = false;
  const std::size_t n = static_cast<std::size_t>(height) * static_cast<std::size_t>(width);
  pcl::PointXYZ* dst = cloud->points.data();
  for (std::size_t i = 0; i < n; ++i, xyz += 3) {
    if (usable3(xyz)) {
      dst[i].x = xyz[0];
      dst[i].y = xyz[1];
      dst[i].z = xyz[2];
    } else {
      dst[i].x = dst[i].y = dst[i].z = kNaN;
    }
  }
  return cloud;
}

RGBCloud::Ptr make_rgb_cloud(const float* xyz, const std::uint8_t* rgb, int height, int width) {
  RGBCloud::Ptr cloud(new RGBCloud(static_cast<std::uint32_t>(width), static_cast<std::uint32_t>(height)));
  cloud->is_dense = false;
  const std::size_t n = static_cast<std::size_t>(height) * static_cast<std::size_t>(width);
  pcl::PointXYZRGBA* dst = cloud->points.data();
  for (std::size_t i = 0; i < n; ++i, xyz += 3, rgb += 3) {
    if (finite3(xyz)) {
      dst[i].x = xyz[0];
      dst[i].y = xyz[1];
      dst[i].z = xyz[2];
    } else {
      dst[i].x = dst[i].y = dst[i].z = kNaN;
    }
    dst[i].r = rgb[0];
    dst[i].g = rgb[1];
    dst[i].b = rgb[2];
    dst[i].a = 255;
  }
  return cloud;
}

NormalCloud::Ptr make_normal_cloud(const float* normals, int height, int width) {
  NormalCloud::Ptr cloud(new NormalCloud(static_cast<std::uint32_t>(width), static_cast<std::uint32_t>(height)));
  cloud->is_dense = false;
  const std::size_t n = static_cast<std::size_t>(height) * static_cast<std::size_t>(width);
  pcl::Normal* dst = cloud->points.data();
  for (std::size_t i = 0; i < n; ++i, normals += 3) {
    // PCL's plane and edge code assumes unit normals (non-unit ones made its multi-plane segmentation
    // allocate without bound): normalise in double, and a zero or non-finite normal is undefined.
    const double x = normals[0], y = normals[1], z = normals[2];
    const double scale = std::max({std::fabs(x), std::fabs(y), std::fabs(z)});
    const double norm = scale * std::sqrt((x / scale) * (x / scale) + (y / scale) * (y / scale) + (z / scale) * (z / scale));
    const bool defined = std::isfinite(norm) && norm > 0;
    dst[i].normal_x = defined ? static_cast<float>(x / norm) : kNaN;
    dst[i].normal_y = defined ? static_cast<float>(y / norm) : kNaN;
    dst[i].normal_z = defined ? static_cast<float>(z / norm) : kNaN;
    dst[i].curvature = 0.0f;
  }
  return cloud;
}

} // namespace scenecut
