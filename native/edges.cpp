// PCL OrganizedEdgeFromRGBNormals, run on a thread with a large stack.
#include "scenecut_native.hpp"

#include <pthread.h>

#include <algorithm>
#include <cstring>
#include <exception>
#include <functional>
#include <stdexcept>
#include <string>

#include <pcl/features/organized_edge_detection.h>

namespace scenecut {

namespace {
// pcl::Edge::cannyTraceEdge follows edge chains by recursion, one stack frame per pixel of a
// connected chain of local maxima: on a textured image that exceeds a default 8 MB stack (and
// Python's threads may have less). Run the work on a thread whose stack can hold a chain through
// every pixel; the memory is only reserved, the kernel commits the pages actually touched.
void run_with_stack(std::size_t stack_bytes, const std::function<void()>& fn) {
  struct Job {
    const std::function<void()>* fn;
    std::exception_ptr error;
  } job{&fn, nullptr};
  auto trampoline = [](void* arg) -> void* {
    Job* j = static_cast<Job*>(arg);
    try {
      (*j->fn)();
    } catch (...) {
      j->error = std::current_exception();
    }
    return nullptr;
  };
  pthread_attr_t attr;
  if (pthread_attr_init(&attr) != 0) throw std::runtime_error("pthread_attr_init failed");
  int rc = pthread_attr_setstacksize(&attr, stack_bytes);
  pthread_t thread;
  if (rc == 0) rc = pthread_create(&thread, &attr, trampoline, &job);
  pthread_attr_destroy(&attr);
  if (rc != 0) throw std::runtime_error("cannot start the edge-detection thread: " + std::string(std::strerror(rc)));
  pthread_join(thread, nullptr);
  if (job.error) std::rethrow_exception(job.error);
}
} // namespace

void organized_edges(const RGBCloud::ConstPtr& cloud, const NormalCloud::ConstPtr& normals,
                     const EdgeParams& params, std::uint8_t* out) {
  const std::size_t n = cloud->size();
  auto work = [&] {
    pcl::OrganizedEdgeFromRGBNormals<pcl::PointXYZRGBA, pcl::Normal, pcl::Label> oed;
    oed.setInputCloud(cloud);
    oed.setInputNormals(normals);
    oed.setDepthDisconThreshold(params.depth_discontinuity);
    oed.setMaxSearchNeighbors(params.max_search_neighbors);
    oed.setEdgeType(params.edge_types);
    oed.setHCCannyLowThreshold(params.hc_canny_low);
    oed.setHCCannyHighThreshold(params.hc_canny_high);
    oed.setRGBCannyLowThreshold(params.rgb_canny_low);
    oed.setRGBCannyHighThreshold(params.rgb_canny_high);
    pcl::PointCloud<pcl::Label> labels;
    std::vector<pcl::PointIndices> label_indices;
    oed.compute(labels, label_indices);
    if (labels.size() != n) throw std::runtime_error("PCL OrganizedEdgeFromRGBNormals did not label every pixel");
    for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<std::uint8_t>(labels.points[i].label & EDGE_ALL);
  };
  const bool canny = (params.edge_types & (EDGE_HIGH_CURVATURE | EDGE_RGB_CANNY)) != 0;
  if (!canny) {
    work();
    return;
  }
  // Measured: binary noise needs ~1 MB at 640x480 and ~8 MB at 1920x1440. A chain through every
  // pixel would need one frame (well under 256 bytes) per pixel: reserve that, it costs only
  // address space.
  const std::size_t stack = std::min((std::size_t(16) << 20) + 256 * n, std::size_t(8) << 30);
  run_with_stack(stack, work);
}

} // namespace scenecut
