// scenecut3d._native: pybind11 bindings. Every function validates its arguments itself (a bad call
// raises TypeError/ValueError, never crashes), allocates its outputs while holding the GIL, and
// releases the GIL for everything else: copying the inputs into PCL clouds and the PCL work. The
// input arrays held here keep their buffers alive meanwhile (numpy cannot resize or free a
// referenced buffer). Errors found with the GIL released are std::invalid_argument (ValueError).
// Nothing here keeps state between calls, so concurrent calls from several Python threads are safe.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

#include <pcl/pcl_config.h>

#include "arguments.hpp"
#include "owt.hpp"
#include "scenecut_native.hpp"

namespace py = pybind11;
using namespace scenecut::arguments;

namespace {

// region_moments: regions beyond the pixel count are necessarily empty; allow this many regardless
// so that callers may pass a fixed region count for small images, but no more (each region costs
// ~0.5 kB of accumulators and outputs, written at once).
constexpr std::int64_t kMinRegionLimit = std::int64_t(1) << 20;
// integral_normals: a thread per band of rows; more than this is a mistake, not a machine.
constexpr int kMaxThreads = 64;
// fx, fy (i < 2) must be positive, cx, cy finite.
double positive_or_centre(double value, int i) {
  return i < 2 ? positive(value, i == 0 ? "fx" : "fy") : finite(value, i == 2 ? "cx" : "cy");
}

scenecut::NormalMethod parse_method(const std::string& method) {
  if (method == "covariance") return scenecut::NormalMethod::Covariance;
  if (method == "average_3d_gradient") return scenecut::NormalMethod::Average3DGradient;
  if (method == "average_depth_change") return scenecut::NormalMethod::AverageDepthChange;
  if (method == "simple_3d_gradient") return scenecut::NormalMethod::Simple3DGradient;
  throw py::value_error("method must be one of 'covariance', 'average_3d_gradient', 'average_depth_change', "
                        "'simple_3d_gradient', got '" + method + "'");
}

// ------------------------------------------------------------------------------------------------

py::tuple integral_normals(const py::object& xyz_obj, double max_depth_change_factor, double normal_smoothing_size,
                           const std::string& method, int threads) {
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  const ImageSize size = image_size(xyz, "xyz", 1);
  positive(max_depth_change_factor, "max_depth_change_factor");
  positive(normal_smoothing_size, "normal_smoothing_size");
  if (normal_smoothing_size > 1e6) throw py::value_error("normal_smoothing_size is unreasonably large (> 1e6 pixels)");
  const scenecut::NormalMethod m = parse_method(method);
  if (threads < 1 || threads > kMaxThreads)
    throw py::value_error("threads must be in [1, " + std::to_string(kMaxThreads) + "], got " + std::to_string(threads));

  py::array_t<float> normals({static_cast<py::ssize_t>(size.height), static_cast<py::ssize_t>(size.width), py::ssize_t(3)});
  py::array_t<float> curvature({static_cast<py::ssize_t>(size.height), static_cast<py::ssize_t>(size.width)});
  float* normals_out = normals.mutable_data();
  float* curvature_out = curvature.mutable_data();
  const float* pxyz = xyz.data();
  {
    py::gil_scoped_release release;
    auto cloud = scenecut::make_xyz_cloud(pxyz, size.height, size.width);
    scenecut::integral_normals(*cloud, static_cast<float>(max_depth_change_factor),
                               static_cast<float>(normal_smoothing_size), m, threads, normals_out, curvature_out);
  }
  return py::make_tuple(normals, curvature);
}

py::dict region_moments(const py::object& xyz_obj, const py::object& normals_obj, const py::object& colors_obj,
                        const py::object& labels_obj, std::int64_t n_regions) {
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  auto normals = require<float>(normals_obj, "normals", {-1, -1, 3}, "(H, W, 3)");
  auto colors = require<float>(colors_obj, "colors", {-1, -1, 3}, "(H, W, 3)");
  auto labels = require<std::int32_t>(labels_obj, "labels", {-1, -1}, "(H, W)");
  const ImageSize size = image_size(xyz, "xyz", 0);
  same_size(normals, "normals", size, "xyz", "(H, W, 3)");
  same_size(colors, "colors", size, "xyz", "(H, W, 3)");
  same_size(labels, "labels", size, "xyz", "(H, W)");
  if (n_regions < 0) throw py::value_error("n_regions must be >= 0, got " + std::to_string(n_regions));
  const std::int64_t max_regions = std::max<std::int64_t>(static_cast<std::int64_t>(size.pixels()), kMinRegionLimit);
  if (n_regions > max_regions)
    throw py::value_error("n_regions must be at most max(H*W, 2**20) = " + std::to_string(max_regions) +
                          " (regions beyond the pixel count are empty), got " + std::to_string(n_regions));

  const py::ssize_t r = static_cast<py::ssize_t>(n_regions);
  py::array_t<std::int64_t> count(r), count_n(r);
  py::array_t<double> sum_x({r, py::ssize_t(3)}), sum_n({r, py::ssize_t(3)}), sum_c({r, py::ssize_t(3)}),
      sum_cc({r, py::ssize_t(3)}), sum_z3(r), sum_image({r, py::ssize_t(5)});
  py::array_t<double> sum_xx({r, py::ssize_t(3), py::ssize_t(3)}), sum_nn({r, py::ssize_t(3), py::ssize_t(3)});
  const scenecut::MomentsOut out{count.mutable_data(), sum_x.mutable_data(), sum_xx.mutable_data(),
                                 count_n.mutable_data(), sum_n.mutable_data(), sum_nn.mutable_data(),
                                 sum_c.mutable_data(), sum_cc.mutable_data(), sum_z3.mutable_data(),
                                 sum_image.mutable_data()};
  // The input buffers are read in place (the arrays held here keep them alive): this function
  // only reads, and checks each label as it reads it.
  const float* px = xyz.data();
  const float* pn = normals.data();
  const float* pc = colors.data();
  const std::int32_t* pl = labels.data();
  std::ptrdiff_t bad;
  {
    py::gil_scoped_release release;
    bad = scenecut::region_moments(px, pn, pc, pl, size.height, size.width, n_regions, out);
  }
  if (bad >= 0) {
    const auto row = bad / size.width, col = bad % size.width;
    throw py::value_error("labels must be -1 (ignored) or in [0, n_regions=" + std::to_string(n_regions) +
                          "), got " + std::to_string(pl[bad]) + " at pixel (" + std::to_string(row) + ", " +
                          std::to_string(col) + ")");
  }
  py::dict result;
  result["count"] = count;
  result["sum_x"] = sum_x;
  result["sum_xx"] = sum_xx;
  result["count_n"] = count_n;
  result["sum_n"] = sum_n;
  result["sum_nn"] = sum_nn;
  result["sum_c"] = sum_c;
  result["sum_cc"] = sum_cc;
  result["sum_z3"] = sum_z3;
  result["sum_image"] = sum_image;
  return result;
}

void keep_plane_inliers(const py::object& labels_obj, const py::object& xyz_obj, const py::object& planes_obj,
                        double max_distance) {
  auto labels = require_buffer<std::int32_t>(labels_obj, "labels", {-1, -1}, "(H, W)");
  const ImageSize size = image_size(labels, "labels", 1);
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  same_size(xyz, "xyz", size, "labels", "(H, W, 3)");
  auto planes = require<float>(planes_obj, "planes", {-1, 4}, "(P, 4)");
  if (std::isnan(max_distance)) throw py::value_error("max_distance must not be NaN");
  std::int32_t* pl = labels.mutable_data();
  const std::int64_t n_planes = planes.shape(0);
  std::ptrdiff_t bad;
  {
    py::gil_scoped_release release;
    bad = scenecut::keep_plane_inliers(pl, xyz.data(), size.pixels(), planes.data(), n_planes,
                                       static_cast<float>(max_distance));
  }
  if (bad >= 0)
    throw py::value_error("labels must be in [0, P=" + std::to_string(n_planes) + "], got " + std::to_string(pl[bad]) +
                          " at pixel (" + std::to_string(bad / size.width) + ", " + std::to_string(bad % size.width) + ")");
}

py::array_t<bool> reliable_depth(const py::object& depth_obj, double max_step) {
  auto depth = require<float>(depth_obj, "depth", {-1, -1}, "(H, W)");
  non_negative(max_step, "max_step");
  const int height = static_cast<int>(depth.shape(0)), width = static_cast<int>(depth.shape(1));
  py::array_t<bool> out({height, width});
  auto* po = reinterpret_cast<std::uint8_t*>(out.mutable_data());
  {
    py::gil_scoped_release release;
    scenecut::reliable_depth(depth.data(), height, width, static_cast<float>(max_step), po);
  }
  return out;
}

template <typename T>
py::array_t<T> pair_rows(const std::vector<T>& a, const std::vector<T>& b) {
  py::array_t<T> out({py::ssize_t(2), static_cast<py::ssize_t>(a.size())});
  std::copy(a.begin(), a.end(), out.mutable_data());
  std::copy(b.begin(), b.end(), out.mutable_data() + a.size());
  return out;
}

py::array_t<bool> flags(const std::vector<std::uint8_t>& values) {
  py::array_t<bool> out(static_cast<py::ssize_t>(values.size()));
  std::copy(values.begin(), values.end(), reinterpret_cast<std::uint8_t*>(out.mutable_data()));
  return out;
}

py::dict contour_pairs(const py::object& leaf_obj, const py::object& group_obj, const py::object& normals_obj,
                       const py::object& xyz_obj, int reach, double continuous_step, double flat_cos) {
  auto leaf = require<std::int32_t>(leaf_obj, "leaf_labels", {-1, -1}, "(H, W)");
  const ImageSize size = image_size(leaf, "leaf_labels", 1);
  auto group = require<std::int64_t>(group_obj, "group_of_leaf", {-1}, "(L,)");
  auto normals = require<float>(normals_obj, "normals", {-1, -1, 3}, "(H, W, 3)");
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  same_size(normals, "normals", size, "leaf_labels", "(H, W, 3)");
  same_size(xyz, "xyz", size, "leaf_labels", "(H, W, 3)");
  if (reach < 1) throw py::value_error("reach must be >= 1, got " + std::to_string(reach));
  non_negative(continuous_step, "continuous_step");
  finite(flat_cos, "flat_cos");
  scenecut::ContourPairs pairs;
  std::ptrdiff_t bad;
  {
    py::gil_scoped_release release;
    bad = scenecut::contour_pairs(leaf.data(), group.data(), group.shape(0), normals.data(), xyz.data(), size.height,
                                  size.width, reach, static_cast<float>(continuous_step), flat_cos, pairs);
  }
  if (bad >= 0)
    throw py::value_error("leaf_labels must be in [0, L=" + std::to_string(group.shape(0)) + "), got " +
                          std::to_string(leaf.data()[bad]) + " at pixel (" + std::to_string(bad / size.width) + ", " +
                          std::to_string(bad % size.width) + ")");
  py::dict result;
  result["sides"] = pair_rows(pairs.side_a, pairs.side_b);
  result["leaves"] = pair_rows(pairs.leaf_a, pairs.leaf_b);
  result["meets"] = flags(pairs.meets);
  result["measured"] = flags(pairs.measured);
  result["convex"] = flags(pairs.convex);
  result["oriented"] = flags(pairs.oriented);
  return result;
}

py::dict segment_table(const py::object& labels_obj, std::int64_t n_segments, const py::object& xyz_obj,
                       const py::object& valid_obj, const py::object& color_obj, const py::object& planes_obj) {
  auto labels = require<std::int32_t>(labels_obj, "labels", {-1, -1}, "(H, W)");
  const ImageSize size = image_size(labels, "labels", 1);
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  auto valid = require<bool>(valid_obj, "valid", {-1, -1}, "(H, W)");
  auto color = require<std::uint8_t>(color_obj, "color", {-1, -1, 3}, "(H, W, 3)");
  same_size(xyz, "xyz", size, "labels", "(H, W, 3)");
  same_size(valid, "valid", size, "labels", "(H, W)");
  same_size(color, "color", size, "labels", "(H, W, 3)");
  if (n_segments < 0 || n_segments > static_cast<std::int64_t>(size.pixels()))
    throw py::value_error("n_segments must be in [0, H*W = " + std::to_string(size.pixels()) + "], got " +
                          std::to_string(n_segments));
  auto planes = require<double>(planes_obj, "planes", {n_segments, 4}, "(n_segments, 4)");
  const std::int32_t* pl = labels.data();
  const std::uint8_t* pv = reinterpret_cast<const std::uint8_t*>(valid.data());
  scenecut::SegmentPixels pixels;
  std::ptrdiff_t bad;
  {
    py::gil_scoped_release release;
    bad = scenecut::copy_segment_pixels(pl, pv, size.pixels(), n_segments, pixels);
  }
  if (bad >= 0)
    throw py::value_error("labels must be in [0, n_segments=" + std::to_string(n_segments) + "], got " +
                          std::to_string(pl[bad]) + " at pixel (" + std::to_string(bad / size.width) + ", " +
                          std::to_string(bad % size.width) + ")");
  const py::ssize_t n = static_cast<py::ssize_t>(n_segments);
  py::array_t<std::int64_t> pixel_count(n + 1), color_sum({n + 1, py::ssize_t(3)}), box({n, py::ssize_t(4)}),
      point_start(n + 1), indices(static_cast<py::ssize_t>(pixels.points));
  py::array_t<double> sum_x({n, py::ssize_t(3)}), plane_sq(n), sum_z3(n);
  py::array_t<float> low({n, py::ssize_t(3)}), high({n, py::ssize_t(3)});
  const scenecut::SegmentTableOut out{pixel_count.mutable_data(), color_sum.mutable_data(), box.mutable_data(),
                                      point_start.mutable_data(), indices.mutable_data(), sum_x.mutable_data(),
                                      low.mutable_data(), high.mutable_data(), plane_sq.mutable_data(),
                                      sum_z3.mutable_data()};
  {
    py::gil_scoped_release release;
    scenecut::segment_table(pixels, xyz.data(), color.data(), planes.data(), size.height, size.width, n_segments, out);
  }
  py::dict result;
  result["pixel_count"] = pixel_count;
  result["color_sum"] = color_sum;
  result["box"] = box;
  result["point_start"] = point_start;
  result["indices"] = indices;
  result["sum_x"] = sum_x;
  result["low"] = low;
  result["high"] = high;
  result["plane_sq"] = plane_sq;
  result["sum_z3"] = sum_z3;
  return result;
}

py::tuple organized_planes(const py::object& xyz_obj, const py::object& normals_obj, std::int64_t min_inliers,
                           double angular_threshold_deg, double distance_threshold, double max_curvature) {
  const scenecut::PlaneParams params = plane_params(min_inliers, angular_threshold_deg, distance_threshold, max_curvature);
  return planes_of(xyz_obj, normals_obj, [&params](const auto& cloud, const auto& normal_cloud, std::int32_t* labels) {
    return scenecut::plane_labels(*cloud, scenecut::organized_planes(cloud, normal_cloud, params), labels);
  });
}

template <typename T>
py::array_t<T> to_array(const std::vector<T>& values) {
  py::array_t<T> out(static_cast<py::ssize_t>(values.size()));
  std::copy(values.begin(), values.end(), out.mutable_data());
  return out;
}

void check_grid(std::int64_t height, std::int64_t width) {
  if (height < 1 || width < 1 || height * width > kMaxPixels)
    throw py::value_error("the grid needs 1 <= height, width and height * width <= 2**28, got " + std::to_string(height) +
                          " x " + std::to_string(width));
}

void put_rag(py::dict& result, const scenecut::RegionAdjacency& rag) {
  result["vertex_map"] = to_array(rag.vertex_map);
  result["edge_map"] = to_array(rag.edge_map);
  result["rag_sources"] = to_array(rag.rag_sources);
  result["rag_targets"] = to_array(rag.rag_targets);
  result["rag_vertices"] = rag.rag_vertices;
}

py::dict mean_pb_hierarchy_of_maps(const py::object& strength_obj, const py::object& orientation_obj) {
  auto strength = require<float>(strength_obj, "strength", {-1, -1}, "(H, W)");
  const std::int64_t height = strength.shape(0), width = strength.shape(1);
  check_grid(height, width);
  const std::string shape = "(" + std::to_string(height) + ", " + std::to_string(width) + ") as strength";
  auto orientation = require<float>(orientation_obj, "orientation", {strength.shape(0), strength.shape(1)}, shape.c_str());
  const float* ps = strength.data();
  const float* po = orientation.data();
  scenecut::MeanPbHierarchy h;
  {
    py::gil_scoped_release release;
    h = scenecut::mean_pb_hierarchy_of_maps(static_cast<int>(height), static_cast<int>(width), ps, po);
  }
  py::dict result;
  result["parents"] = to_array(h.parents);
  result["altitudes"] = to_array(h.altitudes);
  put_rag(result, h.rag);
  return result;
}

void integrate_tsdf(const py::object& tsdf_obj, const py::object& weight_obj, const py::object& color_obj,
                    const py::object& keys_obj, const py::object& index_obj, const py::object& depth_obj,
                    const py::object& rgb_obj, const py::object& intrinsic_obj, const py::object& world_to_camera_obj,
                    double voxel_size, double sdf_trunc, double depth_max, int threads, const py::object& fresh_obj) {
  auto tsdf = require_buffer<float>(tsdf_obj, "tsdf", {-1, -1, -1, -1, 1}, "(capacity, r, r, r, 1)");
  const py::ssize_t capacity = tsdf.shape(0), r = tsdf.shape(1);
  if (r < 1 || r > 64 || tsdf.shape(2) != r || tsdf.shape(3) != r)
    throw py::value_error("tsdf must have shape (capacity, r, r, r, 1) with 1 <= r <= 64, got " + shape_str(tsdf));
  const std::string block_shape = "(" + std::to_string(capacity) + ", " + std::to_string(r) + ", " +
                                  std::to_string(r) + ", " + std::to_string(r) + ", ";
  auto weight = require_buffer<float>(weight_obj, "weight", {capacity, r, r, r, 1}, (block_shape + "1) as tsdf").c_str());
  const bool with_color = !color_obj.is_none(), with_rgb = !rgb_obj.is_none();
  py::array_t<float, py::array::c_style> color;
  if (with_color)
    color = require_buffer<float>(color_obj, "color", {capacity, r, r, r, 3}, (block_shape + "3) as tsdf").c_str());
  auto keys = require<std::int32_t>(keys_obj, "keys", {-1, 3}, "(n, 3)");
  auto index = require<std::int64_t>(index_obj, "index", {keys.shape(0)}, "(n,) as keys");
  py::array_t<std::uint8_t, py::array::c_style> fresh;
  if (!fresh_obj.is_none()) fresh = require<std::uint8_t>(fresh_obj, "fresh", {keys.shape(0)}, "(n,) as keys");
  auto depth = require<float>(depth_obj, "depth", {-1, -1}, "(H, W)");
  const ImageSize size = image_size(depth, "depth", 1);
  py::array_t<std::uint8_t, py::array::c_style> rgb;
  if (with_rgb) {
    rgb = require<std::uint8_t>(rgb_obj, "rgb", {-1, -1, 3}, "(H, W, 3)");
    same_size(rgb, "rgb", size, "depth", "(H, W, 3)");
  }
  auto intrinsic = require<double>(intrinsic_obj, "intrinsic", {3, 3}, "(3, 3)");
  auto world_to_camera = require<double>(world_to_camera_obj, "world_to_camera", {4, 4}, "(4, 4)");
  scenecut::TsdfVolume volume{tsdf.mutable_data(), weight.mutable_data(), with_color ? color.mutable_data() : nullptr,
                              static_cast<std::int64_t>(capacity), static_cast<int>(r),
                              static_cast<float>(positive(voxel_size, "voxel_size"))};
  scenecut::DepthFrame frame{depth.data(), with_rgb ? rgb.data() : nullptr, size.height, size.width, {}, {},
                             static_cast<float>(positive(sdf_trunc, "sdf_trunc")),
                             static_cast<float>(positive(depth_max, "depth_max"))};
  const double* k = intrinsic.data();
  const double intrinsic_values[4] = {k[0], k[4], k[2], k[5]};
  for (int i = 0; i < 4; ++i) frame.intrinsic[i] = positive_or_centre(intrinsic_values[i], i);
  for (int i = 0; i < 12; ++i) frame.world_to_camera[i] = finite(world_to_camera.data()[i], "world_to_camera");
  if (threads < 1) throw py::value_error("threads must be >= 1, got " + std::to_string(threads));
  const std::int64_t n = keys.shape(0);
  const std::int32_t* pkeys = keys.data();
  const std::int64_t* pindex = index.data();
  py::gil_scoped_release release;
  std::vector<bool> seen(static_cast<std::size_t>(capacity), false);  // threads write their blocks unsynchronised
  for (std::int64_t b = 0; b < n; ++b) {
    if (pindex[b] < 0 || pindex[b] >= capacity)
      throw std::invalid_argument("index[" + std::to_string(b) + "] = " + std::to_string(pindex[b]) +
                                  " is outside the grid's buffer [0, " + std::to_string(capacity) + ")");
    if (seen[pindex[b]])
      throw std::invalid_argument("index[" + std::to_string(b) + "] = " + std::to_string(pindex[b]) +
                                  " appears twice: each block is integrated once");
    seen[pindex[b]] = true;
    for (int a = 0; a < 3; ++a)
      if (pkeys[3 * b + a] < -(1 << 24) || pkeys[3 * b + a] > (1 << 24))
        throw std::invalid_argument("keys[" + std::to_string(b) + "] is beyond 2**24 blocks from the origin");
  }
  const std::uint8_t* pfresh = fresh_obj.is_none() ? nullptr : fresh.data();
  scenecut::integrate_tsdf(volume, pkeys, pindex, pfresh, n, frame, threads);
}

py::tuple frame_points(const py::object& xyz_obj, const py::object& labels_obj, int stride, double depth_max,
                       const py::object& pose_obj) {
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  const ImageSize size = image_size(xyz, "xyz", 1);
  auto labels = require<std::int32_t>(labels_obj, "labels", {-1, -1}, "(H, W)");
  same_size(labels, "labels", size, "xyz", "(H, W)");
  auto pose = require<double>(pose_obj, "camera_to_world", {4, 4}, "(4, 4)");
  if (stride < 1) throw py::value_error("stride must be >= 1, got " + std::to_string(stride));
  double rigid[12];
  for (int i = 0; i < 12; ++i) rigid[i] = finite(pose.data()[i], "camera_to_world");
  if (std::isnan(depth_max)) throw py::value_error("depth_max must not be NaN");
  // numpy compares the float32 depths with a Python float in float32
  const float limit = static_cast<float>(depth_max);
  scenecut::FramePoints points;
  {
    py::gil_scoped_release release;
    points = scenecut::frame_points(xyz.data(), labels.data(), size.height, size.width, stride, limit, rigid);
  }
  const py::ssize_t n = static_cast<py::ssize_t>(points.labels.size());
  py::array_t<double> world({n, py::ssize_t(3)}), rays({n, py::ssize_t(3)});
  py::array_t<std::int32_t> out_labels(n);
  std::copy(points.world.begin(), points.world.end(), world.mutable_data());
  std::copy(points.rays.begin(), points.rays.end(), rays.mutable_data());
  std::copy(points.labels.begin(), points.labels.end(), out_labels.mutable_data());
  return py::make_tuple(world, rays, out_labels);
}

py::array_t<std::int32_t> frame_blocks(const py::object& depth_obj, const py::object& intrinsic_obj,
                                       const py::object& camera_to_world_obj, double voxel_size, int resolution,
                                       int stride, const py::object& offsets_obj, double depth_max,
                                       std::int64_t max_mark) {
  auto depth = require<float>(depth_obj, "depth", {-1, -1}, "(H, W)");
  const ImageSize size = image_size(depth, "depth", 1);
  auto intrinsic = require<double>(intrinsic_obj, "intrinsic", {3, 3}, "(3, 3)");
  auto pose = require<double>(camera_to_world_obj, "camera_to_world", {4, 4}, "(4, 4)");
  auto offsets = require<float>(offsets_obj, "offsets", {-1}, "(k,)");
  if (resolution < 1 || resolution > 64) throw py::value_error("resolution must be in [1, 64], got " + std::to_string(resolution));
  if (stride < 1) throw py::value_error("stride must be >= 1, got " + std::to_string(stride));
  if (offsets.shape(0) < 1 || offsets.shape(0) > 1024) throw py::value_error("offsets must hold 1 to 1024 depths");
  for (py::ssize_t k = 0; k < offsets.shape(0); ++k) finite(offsets.data()[k], "offsets");
  if (max_mark < 0) throw py::value_error("max_mark must be >= 0");
  scenecut::BlockSearch search{depth.data(), size.height, size.width, stride, {}, {},
                               positive(voxel_size, "voxel_size"), resolution, offsets.data(),
                               static_cast<int>(offsets.shape(0)), static_cast<float>(positive(depth_max, "depth_max")),
                               max_mark};
  const double* k = intrinsic.data();
  const double intrinsic_values[4] = {k[0], k[4], k[2], k[5]};
  for (int i = 0; i < 4; ++i) search.intrinsic[i] = positive_or_centre(intrinsic_values[i], i);
  for (int i = 0; i < 12; ++i) search.camera_to_world[i] = finite(pose.data()[i], "camera_to_world");
  std::vector<std::int32_t> blocks;
  {
    py::gil_scoped_release release;
    blocks = scenecut::frame_blocks(search);
  }
  py::array_t<std::int32_t> out({static_cast<py::ssize_t>(blocks.size() / 3), py::ssize_t(3)});
  std::copy(blocks.begin(), blocks.end(), out.mutable_data());
  return out;
}

py::tuple ray_labels(const py::object& label_obj, const py::object& votes_obj, const py::object& table_obj,
                     const py::object& lo_obj, const py::object& dims_obj, const py::object& points_obj,
                     const py::object& rays_obj, int reach, double voxel_size) {
  auto label = require<std::int32_t>(label_obj, "label", {-1, -1, -1, -1, 1}, "(capacity, r, r, r, 1)");
  const py::ssize_t capacity = label.shape(0), r = label.shape(1);
  if (r < 1 || r > 64 || label.shape(2) != r || label.shape(3) != r)
    throw py::value_error("label must have shape (capacity, r, r, r, 1) with 1 <= r <= 64, got " + shape_str(label));
  const std::string same = "(" + std::to_string(capacity) + ", " + std::to_string(r) + ", " + std::to_string(r) +
                           ", " + std::to_string(r) + ", 1) as label";
  auto votes = require<std::int32_t>(votes_obj, "votes", {capacity, r, r, r, 1}, same.c_str());
  auto lo = require<std::int64_t>(lo_obj, "lo", {3}, "(3,)");
  auto dims = require<std::int64_t>(dims_obj, "dims", {3}, "(3,)");
  std::int64_t cells = 1;
  for (int a = 0; a < 3; ++a) {
    if (dims.data()[a] < 1 || dims.data()[a] > (std::int64_t(1) << 30))
      throw py::value_error("dims must be in [1, 2**30], got " + std::to_string(dims.data()[a]));
    if (std::llabs(lo.data()[a]) > (std::int64_t(1) << 40))
      throw py::value_error("lo must be within 2**40 blocks of the origin, got " + std::to_string(lo.data()[a]));
    cells *= dims.data()[a];
    if (cells > (std::int64_t(1) << 31)) throw py::value_error("the table's box holds more than 2**31 blocks");
  }
  auto table = require<std::int32_t>(table_obj, "table", {cells}, "(dims[0] * dims[1] * dims[2],)");
  auto points = require<double>(points_obj, "points", {-1, 3}, "(n, 3)");
  auto rays = require<double>(rays_obj, "rays", {points.shape(0), 3}, "(n, 3) as points");
  if (reach < 0 || reach > 1024) throw py::value_error("reach must be in [0, 1024], got " + std::to_string(reach));
  const double voxel = positive(voxel_size, "voxel_size");
  for (py::ssize_t i = 0; i < points.size(); ++i)
    if (!std::isfinite(points.data()[i]) || std::abs(points.data()[i]) > 1e9 * voxel)
      throw py::value_error("points must be finite and within 1e9 voxels of the origin");
  const py::ssize_t n = points.shape(0);
  py::array_t<std::int64_t> flat(n);
  py::array_t<std::int32_t> labels(n);
  scenecut::VoxelLabels voxels{label.data(), votes.data(), static_cast<std::int64_t>(capacity), static_cast<int>(r), voxel};
  scenecut::BlockTable box{table.data(), {lo.data()[0], lo.data()[1], lo.data()[2]},
                           {dims.data()[0], dims.data()[1], dims.data()[2]}};
  std::int64_t* pflat = flat.mutable_data();
  std::int32_t* plabels = labels.mutable_data();
  const double* ppoints = points.data();
  const double* prays = rays.data();
  {
    py::gil_scoped_release release;
    scenecut::ray_labels(voxels, box, ppoints, prays, n, reach, pflat, plabels);
  }
  return py::make_tuple(flat, labels);
}

} // namespace

PYBIND11_MODULE(_native, m) {
  m.doc() = "scenecut3d native core: PCL's normals and planes on organized clouds, region moments, the oriented "
            "watershed hierarchy, TSDF fusion. Arrays are C-contiguous; the GIL is released during the work.";
  m.attr("PCL_VERSION") = PCL_VERSION_PRETTY;

  m.def("integral_normals", &integral_normals, py::arg("xyz"), py::arg("max_depth_change_factor") = 0.02,
        py::arg("normal_smoothing_size") = 10.0, py::arg("method") = "covariance", py::arg("threads") = 1,
        "PCL IntegralImageNormalEstimation (depth-dependent smoothing, border ignored) of an organized\n"
        "float32 (H, W, 3) cloud. Returns (normals float32 (H, W, 3), curvature float32 (H, W)), NaN where\n"
        "undefined; normals face the camera at the origin. method: 'covariance', 'average_3d_gradient',\n"
        "'average_depth_change' or 'simple_3d_gradient' (curvature is only computed by 'covariance').\n"
        "threads (1 to 64): bands of rows estimated at once, the same normals for any number.");
  m.def("region_moments", &region_moments, py::arg("xyz"), py::arg("normals"), py::arg("colors"), py::arg("labels"),
        py::arg("n_regions"),
        "Per-region sums (float64) in one pass: count, sum_x [R,3], sum_xx [R,3,3] over finite xyz; count_n,\n"
        "sum_n, sum_nn over finite xyz and normal; sum_c, sum_cc (per-channel squares), sum_z3 and\n"
        "sum_image [R,5] (sum of u, v, u^2, uv, v^2; u the column, v the row) over finite xyz.\n"
        "labels int32 (H, W): -1 ignores a pixel, other values must be in [0, n_regions);\n"
        "n_regions <= max(H*W, 2**20).");
  m.def("keep_plane_inliers", &keep_plane_inliers, py::arg("labels"), py::arg("xyz"), py::arg("planes"),
        py::arg("max_distance"),
        "In place: zero the int32 (H, W) labels (1 + index into the float32 (P, 4) planes n.x + d = 0; 0 none) of\n"
        "the pixels whose float32 point is farther than max_distance (compared in float32) from their plane, or\n"
        "has no point (NaN); numpy's float32 arithmetic (products summed in order, then d).");
  m.def("reliable_depth", &reliable_depth, py::arg("depth"), py::arg("max_step"),
        "bool (H, W): the pixels of a float32 (H, W) depth image with a finite depth that no 4-neighbour's finite\n"
        "depth differs from by more than max_step (applied in float32) times the smaller of the two.");
  m.def("contour_pairs", &contour_pairs, py::arg("leaf_labels"), py::arg("group_of_leaf"), py::arg("normals"),
        py::arg("xyz"), py::arg("reach"), py::arg("continuous_step"), py::arg("flat_cos"),
        "The 4-neighbour pixel pairs of an int32 (H, W) leaf labelling whose leaves lie in different groups\n"
        "(int64 (L,) group_of_leaf): row pairs, then column pairs, each in raster order. Returns sides int64 (2, M)\n"
        "(their groups), leaves int32 (2, M), and bool (M,): meets (|z1 - z2| <= continuous_step * min(z1, z2)),\n"
        "measured (both depths finite), convex ((n1 - n2).(x1 - x2) > 0 or n1.n2 >= flat_cos, the float32 normals\n"
        "(H, W, 3) and points (H, W, 3) reach pixels to either side, clamped to the image) and oriented (that product\n"
        "finite). float32 arithmetic as numpy's, products summed in order.");
  m.def("segment_table", &segment_table, py::arg("labels"), py::arg("n_segments"), py::arg("xyz"), py::arg("valid"),
        py::arg("color"), py::arg("planes"),
        "Per-segment table of an int32 (H, W) labelling with labels in [0, n_segments], segments 1 .. n, in one pass:\n"
        "pixel_count [n+1] and color_sum [n+1,3] (int64, of the uint8 colour) per label; box [n,4] x0, y0, x1, y1\n"
        "(ends exclusive); indices: the flat index of every valid pixel labelled >= 1, grouped by label (raster\n"
        "order within), segment s's at point_start[s-1] : point_start[s]; over those points sum_x [n,3] (float64,\n"
        "in raster order), low, high [n,3] (float32), sum_z3 [n] and plane_sq [n], the sum of squared distances\n"
        "n.x + d to the float64 planes [n,4] (n_segments, 4) whose first entry is finite (NaN: none, 0).");
  m.def("organized_planes", &organized_planes, py::arg("xyz"), py::arg("normals"), py::arg("min_inliers") = 1000,
        py::arg("angular_threshold_deg") = 3.0, py::arg("distance_threshold") = 0.02, py::arg("max_curvature") = 0.001,
        "PCL OrganizedMultiPlaneSegmentation::segmentAndRefine. Returns (labels int32 (H, W): 0 none, 1..P;\n"
        "planes float64 (P, 4): least-squares n_x, n_y, n_z, d of each plane's inliers, n.x + d = 0, d >= 0).");
  m.def("integrate_tsdf", &integrate_tsdf, py::arg("tsdf"), py::arg("weight"), py::arg("color"), py::arg("keys"),
        py::arg("index"), py::arg("depth"), py::arg("rgb"), py::arg("intrinsic"), py::arg("world_to_camera"),
        py::arg("voxel_size"), py::arg("sdf_trunc"), py::arg("depth_max"), py::arg("threads") = 1,
        py::arg("fresh") = py::none(),
        "Integrate a depth (H×W float32 metres, 0 or NaN none) and colour (H×W×3 uint8, or None) frame into the\n"
        "blocks keys (n×3 int32) at buffer indices index (n int64, distinct) of an Open3D VoxelBlockGrid, in place:\n"
        "its tsdf, weight and color (or None) attributes as numpy views (capacity, r, r, r, channels) float32. The\n"
        "arithmetic of VoxelBlockGrid.integrate (depth scale 1); world_to_camera is the 4×4 extrinsic. fresh (n\n"
        "uint8, or None): blocks zeroed first (just allocated).");
  m.def("frame_blocks", &frame_blocks, py::arg("depth"), py::arg("intrinsic"), py::arg("camera_to_world"),
        py::arg("voxel_size"), py::arg("resolution"), py::arg("stride"), py::arg("offsets"), py::arg("depth_max"),
        py::arg("max_mark"),
        "(M, 3) int32 coordinates, sorted and unique, of the blocks of r³ voxels holding the voxel nearest to every\n"
        "sample: every stride-th pixel's ray in both directions at its depth (H×W float32 metres, 0 none, at most\n"
        "depth_max) plus each of the float32 offsets (clipped to [0, depth_max]), in float32 as VoxelMap.frame_blocks\n"
        "computes it; duplicates removed by marking a box of at most max_mark blocks, else by sorting.");
  m.def("frame_points", &frame_points, py::arg("xyz"), py::arg("labels"), py::arg("stride"), py::arg("depth_max"),
        py::arg("camera_to_world"),
        "(world, rays, labels) of every stride-th pixel (both directions) of an organized float32 (H, W, 3) cloud\n"
        "whose int32 label is > 0 and depth at most depth_max (compared in float32; NaN: none): its float64 world\n"
        "point under the (4, 4) camera-to-world pose, its unit viewing ray from the camera centre and its label,\n"
        "in raster order (the arithmetic of InstanceMap's numpy: x·R[a,0] + y·R[a,1] + z·R[a,2] + t[a]).");
  m.def("ray_labels", &ray_labels, py::arg("label"), py::arg("votes"), py::arg("table"), py::arg("lo"), py::arg("dims"),
        py::arg("points"), py::arg("rays"), py::arg("reach"), py::arg("voxel_size"),
        "(flat, labels) of n world points (n×3 float64) in a fused map: the flat voxel index of each (-1 unallocated,\n"
        "-2 outside the box) and the label it meets, its voxel's or the first along ±reach voxels of its unit ray\n"
        "(rays n×3); -1 where a read left the box. label, votes: the grid's int32 channels (capacity, r, r, r, 1);\n"
        "table: the buffer index (-1 unallocated) of every block of the box lo .. lo + dims - 1 (int64 3-vectors).");
  m.def("mean_pb_hierarchy_of_maps", &mean_pb_hierarchy_of_maps, py::arg("strength"), py::arg("orientation"),
        "higra's mean_pb_hierarchy (C++, from higra's headers) of float32 (H, W) boundary maps on their 4-adjacency\n"
        "graph, with the GIL released: edge weights higra.weight_graph(graph, strength, mean), orientations\n"
        "higra.weight_graph(graph, orientation, source). Returns a dict: parents, altitudes (the tree), vertex_map,\n"
        "edge_map, rag_sources, rag_targets, rag_vertices (the region adjacency graph).");
}
