// PCL's organized multi-plane segmentation (OrganizedMultiPlaneSegmentation::segmentAndRefine) and the
// least-squares equations of the planes it finds.
#include "scenecut_native.hpp"

#include <algorithm>

#include <Eigen/Eigenvalues>
#include <pcl/common/angles.h>
#include <pcl/segmentation/organized_multi_plane_segmentation.h>
#include <pcl/segmentation/planar_region.h>

namespace scenecut {

// Least-squares plane (PCA in double) through the given points, oriented with d >= 0.
std::array<double, 4> fit_plane(const XYZCloud& cloud, const std::vector<int>& indices) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i : indices) mean += cloud.points[i].getVector3fMap().cast<double>();
  mean /= static_cast<double>(indices.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i : indices) {
    const Eigen::Vector3d d = cloud.points[i].getVector3fMap().cast<double>() - mean;
    cov.noalias() += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d normal = eig.eigenvectors().col(0);  // smallest eigenvalue first
  double d = -normal.dot(mean);
  if (d < 0) {
    normal = -normal;
    d = -d;
  }
  return {normal.x(), normal.y(), normal.z(), d};
}

std::vector<pcl::PointIndices> organized_planes(const XYZCloud::ConstPtr& cloud, const NormalCloud::ConstPtr& normals,
                                                const PlaneParams& params) {
  pcl::OrganizedMultiPlaneSegmentation<pcl::PointXYZ, pcl::Normal, pcl::Label> mps;
  mps.setMinInliers(params.min_inliers);
  mps.setAngularThreshold(pcl::deg2rad(params.angular_threshold_deg));
  mps.setDistanceThreshold(params.distance_threshold);
  mps.setMaximumCurvature(params.max_curvature);
  mps.setInputNormals(normals);
  mps.setInputCloud(cloud);
  // segmentAndRefine's inliers without its region contours: PCL traces those with a loop that never
  // ends (memory grows until std::bad_alloc) when refinement leaves a plane's pixels disconnected.
  std::vector<pcl::ModelCoefficients> coefficients;
  std::vector<pcl::PointIndices> inliers, label_indices;
  std::vector<Eigen::Vector4f, Eigen::aligned_allocator<Eigen::Vector4f>> centroids;
  std::vector<Eigen::Matrix3f, Eigen::aligned_allocator<Eigen::Matrix3f>> covariances;
  pcl::PointCloud<pcl::Label>::Ptr plane_labels(new pcl::PointCloud<pcl::Label>);
  mps.segment(coefficients, inliers, centroids, covariances, *plane_labels, label_indices);
  mps.refine(coefficients, inliers, plane_labels, label_indices);
  return inliers;
}

std::vector<std::array<double, 4>> plane_labels(const XYZCloud& cloud, const std::vector<pcl::PointIndices>& inliers,
                                                std::int32_t* labels_out) {
  std::fill(labels_out, labels_out + cloud.size(), 0);
  std::vector<std::array<double, 4>> planes;
  for (const pcl::PointIndices& plane : inliers) {
    if (plane.indices.empty()) continue;
    planes.push_back(fit_plane(cloud, plane.indices));
    for (int i : plane.indices) labels_out[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(planes.size());
  }
  return planes;
}

} // namespace scenecut
