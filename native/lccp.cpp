// Locally Convex Connected Patches (Stein et al., CVPR 2014) on voxel cloud connectivity
// segmentation supervoxels (Papon et al., CVPR 2013), as in PCL's
// examples/segmentation/example_lccp_segmentation.cpp, with per-pixel labels of the organized cloud.
#include "scenecut_native.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <unordered_map>

#include <pcl/segmentation/lccp_segmentation.h>
#include <pcl/segmentation/supervoxel_clustering.h>

namespace scenecut {

namespace {
// Renumber labels 1..K in row-major order of their first pixel; 0 stays 0.
void compact_labels(std::int32_t* labels, std::size_t n) {
  std::unordered_map<std::int64_t, std::int32_t> ids;
  for (std::size_t i = 0; i < n; ++i) {
    if (labels[i] == 0) continue;
    auto it = ids.emplace(labels[i], static_cast<std::int32_t>(ids.size() + 1)).first;
    labels[i] = it->second;
  }
}
} // namespace

std::size_t finite_points(const RGBCloud& cloud, bool camera_transform, float bounds[6]) {
  std::size_t count = 0;
  for (int k = 0; k < 3; ++k) {
    bounds[k] = std::numeric_limits<float>::infinity();
    bounds[3 + k] = -std::numeric_limits<float>::infinity();
  }
  for (const pcl::PointXYZRGBA& p : cloud.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    ++count;
    float c[3] = {p.x, p.y, p.z};
    if (camera_transform) {  // SupervoxelClustering::transformFunction
      c[0] /= p.z;
      c[1] /= p.z;
      c[2] = std::log(p.z);
    }
    for (int k = 0; k < 3; ++k) {
      bounds[k] = std::min(bounds[k], c[k]);
      bounds[3 + k] = std::max(bounds[3 + k], c[k]);
    }
  }
  return count;
}

void lccp_segmentation(const RGBCloud::ConstPtr& cloud, const LCCPParams& params, std::int32_t* segments_out,
                       std::int32_t* supervoxels_out) {
  const std::size_t n = cloud->size();
  std::fill(segments_out, segments_out + n, 0);
  std::fill(supervoxels_out, supervoxels_out + n, 0);
  float bounds[6];
  if (finite_points(*cloud, false, bounds) == 0) return;

  pcl::SupervoxelClustering<pcl::PointXYZRGBA> super(static_cast<float>(params.voxel_resolution),
                                                     static_cast<float>(params.seed_resolution));
  // Explicit either way: PCL's default behaviour voxelises an organized cloud in (x/z, y/z, log z),
  // an unorganized one in metres; the example switches the transform off unless asked.
  super.setUseSingleCameraTransform(params.use_single_camera_transform);
  super.setInputCloud(cloud);
  super.setColorImportance(static_cast<float>(params.color_importance));
  super.setSpatialImportance(static_cast<float>(params.spatial_importance));
  super.setNormalImportance(static_cast<float>(params.normal_importance));
  std::map<std::uint32_t, pcl::Supervoxel<pcl::PointXYZRGBA>::Ptr> clusters;
  super.extract(clusters);
  if (params.use_supervoxel_refinement) super.refineSupervoxels(2, clusters);
  if (clusters.empty()) return;
  std::multimap<std::uint32_t, std::uint32_t> adjacency;
  super.getSupervoxelAdjacency(adjacency);

  pcl::PointCloud<pcl::PointXYZL>::Ptr labeled = super.getLabeledCloud();
  for (std::size_t i = 0; i < n; ++i) supervoxels_out[i] = static_cast<std::int32_t>(labeled->points[i].label);

  pcl::LCCPSegmentation<pcl::PointXYZRGBA> lccp;
  lccp.setConcavityToleranceThreshold(static_cast<float>(params.concavity_tolerance_deg));
  lccp.setSanityCheck(params.use_sanity_criterion);
  lccp.setSmoothnessCheck(true, static_cast<float>(params.voxel_resolution), static_cast<float>(params.seed_resolution),
                          static_cast<float>(params.smoothness_threshold));
  lccp.setKFactor(params.use_extended_convexity ? 1u : 0u);
  lccp.setInputSupervoxels(clusters, adjacency);
  lccp.setMinSegmentSize(params.min_segment_size);
  lccp.segment();
  lccp.relabelCloud(*labeled);  // supervoxel label -> segment label; 0 (no supervoxel) stays 0
  for (std::size_t i = 0; i < n; ++i) segments_out[i] = static_cast<std::int32_t>(labeled->points[i].label);

  compact_labels(segments_out, n);
  compact_labels(supervoxels_out, n);
}

} // namespace scenecut
