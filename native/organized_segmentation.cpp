// Trevor et al. 2013, "Efficient organized point cloud segmentation with connected components",
// as in PCL's apps/src/organized_segmentation_demo.cpp: multi-plane segmentation with refinement,
// then Euclidean connected components over what the large planes leave.
#include "scenecut_native.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <pcl/segmentation/euclidean_cluster_comparator.h>
#include <pcl/segmentation/organized_connected_component_segmentation.h>

namespace scenecut {

namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
} // namespace

std::vector<std::array<double, 4>> organized_connected_components(const XYZCloud::ConstPtr& cloud,
                                                                  const NormalCloud::ConstPtr& normals,
                                                                  const OCCParams& params,
                                                                  std::int32_t* labels_out) {
  const std::size_t n = cloud->size();

  // -- planes: OrganizedMultiPlaneSegmentation::segmentAndRefine
  const std::vector<pcl::PointIndices> inliers = organized_planes(cloud, normals, params.planes);

  // plane_of[i]: index of the plane pixel i belongs to, or -1.
  std::vector<int> plane_of(n, -1);
  for (std::size_t p = 0; p < inliers.size(); ++p)
    for (int i : inliers[p].indices) plane_of[static_cast<std::size_t>(i)] = static_cast<int>(p);

  // -- objects: Euclidean connected components over everything but the large planes. The demo
  // masks the planes through the comparator's "exclude labels" set, whose meaning PCL 1.13
  // inverts (see euclidean_comparator_set_keeps_labels); removing the large-plane points from
  // the cloud instead gives the intended result whichever way a PCL version reads the set.
  XYZCloud::Ptr masked(new XYZCloud(*cloud));
  for (std::size_t p = 0; p < inliers.size(); ++p) {
    if (inliers[p].indices.size() <= params.large_plane_size) continue;
    for (int i : inliers[p].indices) {
      pcl::PointXYZ& q = masked->points[static_cast<std::size_t>(i)];
      q.x = q.y = q.z = kNaN;
    }
  }
  pcl::EuclideanClusterComparator<pcl::PointXYZ, pcl::Label>::Ptr comparator(
      new pcl::EuclideanClusterComparator<pcl::PointXYZ, pcl::Label>());
  comparator->setInputCloud(masked);
  comparator->setDistanceThreshold(params.cluster_distance, false);
  pcl::OrganizedConnectedComponentSegmentation<pcl::PointXYZ, pcl::Label> occ(comparator);
  occ.setInputCloud(masked);
  pcl::PointCloud<pcl::Label> cluster_labels;
  std::vector<pcl::PointIndices> clusters;
  occ.segment(cluster_labels, clusters);

  // -- final labels. A pixel of an accepted object cluster is that object, even if it was on a
  // small plane (a box face); the other plane pixels keep their plane. Planes left without
  // pixels are dropped and the rest renumbered 1..P in PCL's order, objects P+1.. in row-major
  // order of their first pixel.
  std::vector<int> object_of(n, -1);
  int n_objects = 0;
  for (const pcl::PointIndices& cluster : clusters) {
    if (cluster.indices.size() < params.min_cluster_size || cluster.indices.empty()) continue;
    for (int i : cluster.indices) object_of[static_cast<std::size_t>(i)] = n_objects;
    ++n_objects;
  }
  std::vector<std::size_t> kept(inliers.size(), 0);
  for (std::size_t i = 0; i < n; ++i)
    if (plane_of[i] >= 0 && object_of[i] < 0) ++kept[static_cast<std::size_t>(plane_of[i])];
  std::vector<int> plane_id(inliers.size(), 0);
  std::vector<std::array<double, 4>> planes;
  for (std::size_t p = 0; p < inliers.size(); ++p) {
    if (kept[p] == 0) continue;
    planes.push_back(fit_plane(*cloud, inliers[p].indices));
    plane_id[p] = static_cast<int>(planes.size());
  }
  const int n_planes = static_cast<int>(planes.size());
  for (std::size_t i = 0; i < n; ++i) {
    if (object_of[i] >= 0)
      labels_out[i] = n_planes + 1 + object_of[i];
    else if (plane_of[i] >= 0)
      labels_out[i] = plane_id[static_cast<std::size_t>(plane_of[i])];
    else
      labels_out[i] = 0;
  }
  return planes;
}

bool euclidean_comparator_set_keeps_labels() {
  // Two adjacent points, both labelled 7, with the set {7}: if the comparator joins them the set
  // lists the labels to keep; if it separates them the set lists labels to exclude.
  XYZCloud::Ptr cloud(new XYZCloud(2, 1));
  cloud->points[0].x = 0.0f; cloud->points[0].y = 0.0f; cloud->points[0].z = 1.0f;
  cloud->points[1].x = 0.001f; cloud->points[1].y = 0.0f; cloud->points[1].z = 1.0f;
  pcl::PointCloud<pcl::Label>::Ptr labels(new pcl::PointCloud<pcl::Label>(2, 1));
  labels->points[0].label = labels->points[1].label = 7;
  using Comparator = pcl::EuclideanClusterComparator<pcl::PointXYZ, pcl::Label>;
  Comparator::ExcludeLabelSetPtr set(new Comparator::ExcludeLabelSet{7});
  Comparator comparator;
  comparator.setInputCloud(cloud);
  comparator.setLabels(labels);
  comparator.setExcludeLabels(set);
  comparator.setDistanceThreshold(0.01f, false);
  return comparator.compare(0, 1);
}

} // namespace scenecut
