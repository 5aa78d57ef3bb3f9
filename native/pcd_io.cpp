// PCD files through PCL's own reader and writer (pcl::PCDReader, pcl::PCDWriter): every PCD
// encoding (ascii, binary, binary_compressed) and field layout PCL itself reads.
#include "scenecut_native.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <stdexcept>

#include <pcl/exceptions.h>
#include <pcl/io/pcd_io.h>

namespace scenecut {

namespace {
std::uint64_t file_size(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw std::invalid_argument("cannot open PCD file '" + path + "'");
  return static_cast<std::uint64_t>(in.tellg());
}
} // namespace

PCDFile read_pcd(const std::string& path) {
  PCDFile file;
  Eigen::Vector4f origin;
  Eigen::Quaternionf orientation;
  int version = 0;
  pcl::PCDReader reader;
  int status;
  try {
    // PCL's read() crashes on some files its header parser accepts (no FIELDS, no DATA line, a body
    // shorter than the header says): refuse those from the header first.
    pcl::PCLPointCloud2 header;
    int data_type = 0;
    unsigned int data_idx = 0;
    if (reader.readHeader(path, header, origin, orientation, version, data_type, data_idx) < 0)
      throw std::invalid_argument("PCL cannot read the header of PCD file '" + path +
                                  "' (its reader reported why on stderr)");
    const std::uint64_t body = std::uint64_t(header.width) * header.height * header.point_step;
    const std::uint64_t size = file_size(path);
    if (header.fields.empty() || body == 0 || data_idx == 0 || data_type < 0 || data_type > 2 || data_idx > size ||
        (data_type == 1 && size - data_idx < body) || (data_type == 2 && size - data_idx < 8))
      throw std::invalid_argument("PCD file '" + path + "' is not a complete PCD file: its header names no fields, "
                                  "no points or no DATA, or its data is shorter than the header says");
    status = reader.read(path, file.cloud, origin, orientation, version);
  } catch (const pcl::PCLException& e) {
    throw std::invalid_argument("PCL cannot read PCD file '" + path + "': " + std::string(e.what()));
  }
  if (status < 0)
    throw std::invalid_argument("PCL cannot read PCD file '" + path + "' (its reader reported why on stderr): "
                                "not a PCD file, a truncated one, or a header that does not match its data");
  for (int k = 0; k < 4; ++k) file.origin[k] = origin[k];
  file.orientation[0] = orientation.w();
  file.orientation[1] = orientation.x();
  file.orientation[2] = orientation.y();
  file.orientation[3] = orientation.z();
  return file;
}

WriteError write_xyzrgbl_pcd(const std::string& path, const float* xyz, const std::uint8_t* rgb, const std::uint32_t* labels,
                             int height, int width, bool compressed, const float origin[3], const float orientation[4]) {
  pcl::PointCloud<pcl::PointXYZRGBL> cloud(static_cast<std::uint32_t>(width), static_cast<std::uint32_t>(height));
  cloud.is_dense = false;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::size_t n = static_cast<std::size_t>(height) * static_cast<std::size_t>(width);
  for (std::size_t i = 0; i < n; ++i, xyz += 3, rgb += 3) {
    pcl::PointXYZRGBL& p = cloud[i];
    const bool valid = std::isfinite(xyz[0]) && std::isfinite(xyz[1]) && std::isfinite(xyz[2]);
    p.x = valid ? xyz[0] : nan;
    p.y = valid ? xyz[1] : nan;
    p.z = valid ? xyz[2] : nan;
    p.r = rgb[0];
    p.g = rgb[1];
    p.b = rgb[2];
    p.a = 255;
    p.label = labels[i];
  }
  // The sensor's pose in the cloud's frame: the PCD's VIEWPOINT.
  cloud.sensor_origin_ = Eigen::Vector4f(origin[0], origin[1], origin[2], 0.0f);
  cloud.sensor_orientation_ = Eigen::Quaternionf(orientation[0], orientation[1], orientation[2], orientation[3]);
  pcl::PCDWriter writer;
  errno = 0;
  try {
    if ((compressed ? writer.writeBinaryCompressed(path, cloud) : writer.writeBinary(path, cloud)) >= 0) return {0, ""};
  } catch (const std::exception& e) {  // pcl::IOException, and boost's from PCL's file lock
    return {errno, e.what()};
  }
  return {errno, "PCL's PCDWriter failed"};
}

} // namespace scenecut
