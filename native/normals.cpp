// Integral-image normal estimation.
#include "scenecut_native.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <future>
#include <limits>
#include <memory>
#include <stdexcept>
#include <vector>

#include <pcl/features/integral_image_normal.h>

namespace scenecut {

namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
} // namespace

void integral_normals(XYZCloud& cloud, float max_depth_change_factor, float normal_smoothing_size,
                      NormalMethod method, int threads, float* normals_out, float* curvature_out) {
  const int height = static_cast<int>(cloud.height), width = static_cast<int>(cloud.width);
  const std::size_t n = cloud.size();
  auto fill_nan = [&] {
    for (std::size_t i = 0; i < n; ++i) {
      normals_out[3 * i] = normals_out[3 * i + 1] = normals_out[3 * i + 2] = kNaN;
      curvature_out[i] = kNaN;
    }
  };

  // With BORDER_POLICY_IGNORE PCL leaves a border of int(smoothing) pixels undefined and assumes
  // the window of every interior pixel fits the image. An image without interior has no normal
  // (and would make PCL's unsigned border arithmetic wrap).
  const int border = static_cast<int>(normal_smoothing_size);
  const int min_side = std::max(3, 2 * border + 1);
  if (height < min_side || width < min_side) {
    fill_nan();
    return;
  }
  // Depth-dependent smoothing widens the window to int(smoothing + z/10) pixels, unbounded in z:
  // beyond 2*border+1 PCL would read outside its integral image. Such points (z > ~10*(s+2) m,
  // i.e. not metres) get no normal.
  const float max_rect = static_cast<float>(2 * border + 2);
  for (std::size_t i = 0; i < n; ++i) {
    pcl::PointXYZ& p = cloud.points[i];
    if (std::isfinite(p.z) && normal_smoothing_size + p.z / 10.0f >= max_rect) {
      p.x = p.y = p.z = kNaN;
    }
  }

  using NE = pcl::IntegralImageNormalEstimation<pcl::PointXYZ, pcl::Normal>;
  auto estimator = [&] {
    auto ne = std::make_unique<NE>();
    switch (method) {
      case NormalMethod::Covariance: ne->setNormalEstimationMethod(NE::COVARIANCE_MATRIX); break;
      case NormalMethod::Average3DGradient: ne->setNormalEstimationMethod(NE::AVERAGE_3D_GRADIENT); break;
      case NormalMethod::AverageDepthChange: ne->setNormalEstimationMethod(NE::AVERAGE_DEPTH_CHANGE); break;
      case NormalMethod::Simple3DGradient: ne->setNormalEstimationMethod(NE::SIMPLE_3D_GRADIENT); break;
    }
    ne->setMaxDepthChangeFactor(max_depth_change_factor);
    ne->setNormalSmoothingSize(normal_smoothing_size);
    ne->setDepthDependentSmoothing(true);
    ne->setBorderPolicy(NE::BORDER_POLICY_IGNORE);
    // Non-owning pointer to the caller's cloud (it outlives the estimator).
    ne->setInputCloud(XYZCloud::ConstPtr(&cloud, [](const XYZCloud*) {}));
    ne->setViewPoint(0.0f, 0.0f, 0.0f);  // normals point toward the camera at the origin
    return ne;
  };
  auto write = [&](std::size_t i, const pcl::Normal& q) {
    if (std::isfinite(q.normal_x) && std::isfinite(q.normal_y) && std::isfinite(q.normal_z)) {
      normals_out[3 * i] = q.normal_x;
      normals_out[3 * i + 1] = q.normal_y;
      normals_out[3 * i + 2] = q.normal_z;
      curvature_out[i] = q.curvature;  // NaN for the gradient methods (PCL computes none)
    } else {
      normals_out[3 * i] = normals_out[3 * i + 1] = normals_out[3 * i + 2] = kNaN;
      curvature_out[i] = kNaN;
    }
  };

  const int bands = std::clamp(threads, 1, height - 2 * border);
  if (bands == 1) {
    auto ne = estimator();
    NormalCloud out;
    ne->compute(out);
    if (out.size() != n)
      throw std::runtime_error("PCL IntegralImageNormalEstimation did not produce one normal per pixel");
    for (std::size_t i = 0; i < n; ++i) write(i, out.points[i]);
    return;
  }
  // One band of rows per thread, each PCL's estimator on the whole cloud (its own integral images
  // and distance map, about an eighth of the work) asked for the band's interior pixels: the same
  // computePointNormal on the same integral images, so the same normals as one estimator. Interior
  // pixels only: asked for indices, PCL's BORDER_POLICY_IGNORE also computes the innermost row and
  // column of the bottom and right borders, which it leaves undefined on the whole cloud.
  fill_nan();
  const int interior_rows = height - 2 * border;
  auto band = [&](int k) {
    pcl::IndicesPtr indices(new pcl::Indices);
    const int v0 = border + interior_rows * k / bands, v1 = border + interior_rows * (k + 1) / bands;
    indices->reserve(static_cast<std::size_t>(v1 - v0) * static_cast<std::size_t>(width - 2 * border));
    for (int v = v0; v < v1; ++v)
      for (int u = border; u < width - border; ++u) indices->push_back(v * width + u);
    auto ne = estimator();
    ne->setIndices(indices);
    NormalCloud out;
    ne->compute(out);
    if (out.size() != indices->size())
      throw std::runtime_error("PCL IntegralImageNormalEstimation did not produce one normal per index");
    for (std::size_t j = 0; j < indices->size(); ++j) write(static_cast<std::size_t>((*indices)[j]), out.points[j]);
  };
  std::vector<std::future<void>> others;
  others.reserve(static_cast<std::size_t>(bands - 1));
  for (int k = 1; k < bands; ++k) others.push_back(std::async(std::launch::async, band, k));
  std::exception_ptr failure;
  try {
    band(0);
  } catch (...) {
    failure = std::current_exception();
  }
  for (auto& other : others) {  // every thread joined before the cloud and outputs it writes go away
    try {
      other.get();
    } catch (...) {
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
}

} // namespace scenecut
