// scenecut3d._pcl_methods: PCL's organized edges, Trevor et al. connected components and LCCP, linked
// with Debian's PCL feature and segmentation libraries (and their filter, search and sample-consensus
// libraries: 35 MB resident, relocated when loaded), in a module loaded only by what runs them. The
// segmentation core (scenecut3d._native) builds the PCL classes it needs from PCL's headers and links
// PCL's common library alone; these, the peers' methods, stay PCL's own builds. The conventions of
// bindings.cpp: arguments checked here, the GIL released for the work.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "arguments.hpp"
#include "scenecut_native.hpp"

namespace py = pybind11;
using namespace scenecut::arguments;

namespace {

py::array_t<std::uint8_t> organized_edges(const py::object& xyz_obj, const py::object& rgb_obj,
                                          const py::object& normals_obj, double depth_discontinuity,
                                          int max_search_neighbors, int edge_types, double hc_canny_low,
                                          double hc_canny_high, double rgb_canny_low, double rgb_canny_high) {
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  auto rgb = require<std::uint8_t>(rgb_obj, "rgb", {-1, -1, 3}, "(H, W, 3)");
  auto normals = require<float>(normals_obj, "normals", {-1, -1, 3}, "(H, W, 3)");
  const ImageSize size = image_size(xyz, "xyz", 1);
  same_size(rgb, "rgb", size, "xyz", "(H, W, 3)");
  same_size(normals, "normals", size, "xyz", "(H, W, 3)");
  scenecut::EdgeParams params;
  params.depth_discontinuity = static_cast<float>(positive(depth_discontinuity, "depth_discontinuity"));
  if (max_search_neighbors < 0)
    throw py::value_error("max_search_neighbors must be >= 0, got " + std::to_string(max_search_neighbors));
  // A search across a hole steps at least 1/8 pixel along u or v (or finds its own pixel), so past
  // 8 * max(H, W) + 1 steps every search has left the image: clamping changes no result.
  params.max_search_neighbors =
      static_cast<int>(std::min<std::int64_t>(max_search_neighbors, 8 * std::int64_t(std::max(size.height, size.width)) + 1));
  if (edge_types < 0 || edge_types > scenecut::EDGE_ALL)
    throw py::value_error("edge_types must be a bitwise OR of the EDGE_* constants (0..31), got " +
                          std::to_string(edge_types));
  params.edge_types = edge_types;
  params.hc_canny_low = static_cast<float>(non_negative(hc_canny_low, "hc_canny_low"));
  params.hc_canny_high = static_cast<float>(non_negative(hc_canny_high, "hc_canny_high"));
  params.rgb_canny_low = static_cast<float>(non_negative(rgb_canny_low, "rgb_canny_low"));
  params.rgb_canny_high = static_cast<float>(non_negative(rgb_canny_high, "rgb_canny_high"));

  py::array_t<std::uint8_t> out({static_cast<py::ssize_t>(size.height), static_cast<py::ssize_t>(size.width)});
  std::uint8_t* pout = out.mutable_data();
  const float* pxyz = xyz.data();
  const std::uint8_t* prgb = rgb.data();
  const float* pnormals = normals.data();
  {
    py::gil_scoped_release release;
    auto cloud = scenecut::make_rgb_cloud(pxyz, prgb, size.height, size.width);
    auto normal_cloud = scenecut::make_normal_cloud(pnormals, size.height, size.width);
    scenecut::organized_edges(cloud, normal_cloud, params, pout);
  }
  return out;
}

py::tuple organized_connected_components(const py::object& xyz_obj, const py::object& normals_obj,
                                         std::int64_t min_inliers, double angular_threshold_deg,
                                         double distance_threshold, double max_curvature, double cluster_distance,
                                         std::int64_t min_cluster_size, std::int64_t large_plane_size) {
  scenecut::OCCParams params;
  params.planes = plane_params(min_inliers, angular_threshold_deg, distance_threshold, max_curvature);
  params.cluster_distance = static_cast<float>(positive(cluster_distance, "cluster_distance"));
  params.min_cluster_size = as_unsigned(min_cluster_size, "min_cluster_size");
  params.large_plane_size = as_unsigned(large_plane_size, "large_plane_size");
  return planes_of(xyz_obj, normals_obj, [&params](const auto& cloud, const auto& normal_cloud, std::int32_t* labels) {
    return scenecut::organized_connected_components(cloud, normal_cloud, params, labels);
  });
}

// Refuse clouds the adjacency octree cannot voxelise instead of letting PCL abort on an assertion:
// beyond 2**23 voxels from the origin one float32 ulp exceeds a voxel and the octree's depth
// overflows its maximum (this also bounds the extent along an axis to 2**24 voxels).
void check_voxel_reach(const float bounds[6], double voxel_resolution, const std::string& space) {
  for (int k = 0; k < 3; ++k) {
    const double reach = std::max(std::fabs(static_cast<double>(bounds[k])), std::fabs(static_cast<double>(bounds[3 + k])));
    if (!(reach / voxel_resolution <= double(1 << 23)))
      throw std::invalid_argument("the cloud reaches " + std::to_string(reach) + " from the origin along an axis" + space +
                                  ": more than 2**23 voxels of " + std::to_string(voxel_resolution) +
                                  "; increase voxel_resolution");
  }
}

py::tuple lccp_segmentation(const py::object& xyz_obj, const py::object& rgb_obj, double voxel_resolution,
                            double seed_resolution, double color_importance, double spatial_importance,
                            double normal_importance, bool use_single_camera_transform, bool use_supervoxel_refinement,
                            double concavity_tolerance_deg, double smoothness_threshold, std::int64_t min_segment_size,
                            bool use_extended_convexity, bool use_sanity_criterion) {
  auto xyz = require<float>(xyz_obj, "xyz", {-1, -1, 3}, "(H, W, 3)");
  auto rgb = require<std::uint8_t>(rgb_obj, "rgb", {-1, -1, 3}, "(H, W, 3)");
  const ImageSize size = image_size(xyz, "xyz", 1);
  same_size(rgb, "rgb", size, "xyz", "(H, W, 3)");
  scenecut::LCCPParams params;
  // PCL's octrees subtract float epsilon (1.2e-7) from extents before dividing by the resolution and
  // abort on an assertion when the resolution is near it: ask for at least 1e-6.
  params.voxel_resolution = positive(voxel_resolution, "voxel_resolution");
  params.seed_resolution = positive(seed_resolution, "seed_resolution");
  if (voxel_resolution < 1e-6)
    throw py::value_error("voxel_resolution must be at least 1e-6, got " + std::to_string(voxel_resolution));
  if (seed_resolution < voxel_resolution)
    throw py::value_error("seed_resolution must be at least voxel_resolution, got " + std::to_string(seed_resolution) +
                          " < " + std::to_string(voxel_resolution));
  params.color_importance = non_negative(color_importance, "color_importance");
  params.spatial_importance = non_negative(spatial_importance, "spatial_importance");
  params.normal_importance = non_negative(normal_importance, "normal_importance");
  params.use_single_camera_transform = use_single_camera_transform;
  params.use_supervoxel_refinement = use_supervoxel_refinement;
  params.concavity_tolerance_deg = non_negative(concavity_tolerance_deg, "concavity_tolerance_deg");
  if (concavity_tolerance_deg > 180) throw py::value_error("concavity_tolerance_deg must be at most 180");
  params.smoothness_threshold = non_negative(smoothness_threshold, "smoothness_threshold");
  params.min_segment_size = as_unsigned(min_segment_size, "min_segment_size");
  params.use_extended_convexity = use_extended_convexity;
  params.use_sanity_criterion = use_sanity_criterion;

  const py::ssize_t h = size.height, w = size.width;
  py::array_t<std::int32_t> segments({h, w}), supervoxels({h, w});
  std::int32_t* pseg = segments.mutable_data();
  std::int32_t* psv = supervoxels.mutable_data();
  const float* pxyz = xyz.data();
  const std::uint8_t* prgb = rgb.data();
  {
    py::gil_scoped_release release;
    auto cloud = scenecut::make_rgb_cloud(pxyz, prgb, size.height, size.width);
    // Points at z <= 0 have no camera transform (x/z, y/z, log z); see check_voxel_reach for the rest.
    float bounds[6];
    if (scenecut::finite_points(*cloud, false, bounds) > 0) {
      if (use_single_camera_transform && bounds[2] <= 0)
        throw std::invalid_argument(
            "use_single_camera_transform needs every valid point in front of the camera (z > 0), got z = " +
            std::to_string(bounds[2]));
      // PCL's adjacency octree grows its box to hold the raw points even when it voxelises the
      // transformed ones, so both must fit.
      check_voxel_reach(bounds, voxel_resolution, " (m)");
      if (use_single_camera_transform) {
        scenecut::finite_points(*cloud, true, bounds);
        check_voxel_reach(bounds, voxel_resolution, " (x/z, y/z or log z)");
      }
    }
    scenecut::lccp_segmentation(cloud, params, pseg, psv);
  }
  return py::make_tuple(segments, supervoxels);
}

} // namespace

PYBIND11_MODULE(_pcl_methods, m) {
  m.doc() = "scenecut3d's PCL methods: organized edges, Trevor et al. connected components, LCCP. Arrays are "
            "C-contiguous; the GIL is released during the work.";
  m.attr("EDGE_NAN_BOUNDARY") = scenecut::EDGE_NAN_BOUNDARY;
  m.attr("EDGE_OCCLUDING") = scenecut::EDGE_OCCLUDING;
  m.attr("EDGE_OCCLUDED") = scenecut::EDGE_OCCLUDED;
  m.attr("EDGE_HIGH_CURVATURE") = scenecut::EDGE_HIGH_CURVATURE;
  m.attr("EDGE_RGB_CANNY") = scenecut::EDGE_RGB_CANNY;
  m.attr("EDGE_ALL") = scenecut::EDGE_ALL;

  m.def("organized_edges", &organized_edges, py::arg("xyz"), py::arg("rgb"), py::arg("normals"),
        py::arg("depth_discontinuity") = 0.02, py::arg("max_search_neighbors") = 50,
        py::arg("edge_types") = scenecut::EDGE_ALL, py::arg("hc_canny_low") = 0.4, py::arg("hc_canny_high") = 1.1,
        py::arg("rgb_canny_low") = 40.0, py::arg("rgb_canny_high") = 100.0,
        "PCL OrganizedEdgeFromRGBNormals. Returns a uint8 (H, W) bitmask of EDGE_NAN_BOUNDARY (1),\n"
        "EDGE_OCCLUDING (2), EDGE_OCCLUDED (4), EDGE_HIGH_CURVATURE (8), EDGE_RGB_CANNY (16).");
  m.def("organized_connected_components", &organized_connected_components, py::arg("xyz"), py::arg("normals"),
        py::arg("min_inliers") = 1000, py::arg("angular_threshold_deg") = 3.0, py::arg("distance_threshold") = 0.02,
        py::arg("max_curvature") = 0.001, py::arg("cluster_distance") = 0.01, py::arg("min_cluster_size") = 1000,
        py::arg("large_plane_size") = 10000,
        "Trevor et al. 2013 (PCL organized_segmentation_demo): OrganizedMultiPlaneSegmentation::segmentAndRefine,\n"
        "then Euclidean OrganizedConnectedComponentSegmentation of the points not on planes with more than\n"
        "large_plane_size inliers. Returns (labels int32 (H, W): 0 unassigned, 1..P planes, P+1.. objects of at\n"
        "least min_cluster_size points; planes float64 (P, 4): n_x, n_y, n_z, d with n.x + d = 0, d >= 0).");
  m.def("lccp_segmentation", &lccp_segmentation, py::arg("xyz"), py::arg("rgb"), py::arg("voxel_resolution") = 0.0075,
        py::arg("seed_resolution") = 0.03, py::arg("color_importance") = 0.0, py::arg("spatial_importance") = 1.0,
        py::arg("normal_importance") = 4.0, py::arg("use_single_camera_transform") = true,
        py::arg("use_supervoxel_refinement") = false, py::arg("concavity_tolerance_deg") = 10.0,
        py::arg("smoothness_threshold") = 0.1, py::arg("min_segment_size") = 0, py::arg("use_extended_convexity") = false,
        py::arg("use_sanity_criterion") = false,
        "Stein et al. 2014 LCCP (pcl::LCCPSegmentation) on Papon et al. 2013 supervoxels (pcl::SupervoxelClustering)\n"
        "of an organized float32 (H, W, 3) cloud with uint8 (H, W, 3) colour; defaults of PCL's\n"
        "example_lccp_segmentation except use_single_camera_transform (voxels in x/z, y/z, log z; PCL's default\n"
        "for organized clouds, the example's -tvoxel). Returns (segments int32 (H, W), supervoxels int32 (H, W)): 0 where the point\n"
        "is invalid or in no supervoxel, else 1..K in row-major order of each label's first pixel.");
  m.def("_euclidean_comparator_set_keeps_labels", &scenecut::euclidean_comparator_set_keeps_labels,
        py::call_guard<py::gil_scoped_release>(),
        "True if PCL's EuclideanClusterComparator keeps (rather than excludes) the labels of its 'exclude' set.");
}
