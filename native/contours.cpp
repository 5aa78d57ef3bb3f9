// The contour pixel pairs between the groups of a leaf labelling (segmentation._group_contours).
#include "scenecut_native.hpp"

#include <cmath>
#include <cstddef>

namespace scenecut {

std::ptrdiff_t contour_pairs(const std::int32_t* leaf, const std::int64_t* group_of_leaf, std::int64_t n_leaves,
                             const float* normals, const float* xyz, int height, int width, int reach,
                             float continuous_step, double flat_cos, ContourPairs& out) {
  const std::size_t w = static_cast<std::size_t>(width), h = static_cast<std::size_t>(height), pixels = h * w;
  // Each leaf checked as its group is read, and the groups kept: a buffer changed meanwhile cannot index out of range.
  std::vector<std::int64_t> group(pixels);
  for (std::size_t i = 0; i < pixels; ++i) {
    const std::int32_t l = leaf[i];
    if (l < 0 || l >= n_leaves) return static_cast<std::ptrdiff_t>(i);
    group[i] = group_of_leaf[l];
  }
  // One pair (pixel, neighbour) with the pixels `first` and `second` at which its sides' surfaces are
  // compared; float32 arithmetic in numpy's order (einsum: the products summed one after the other).
  auto add = [&](std::size_t pixel, std::size_t neighbour, std::size_t first, std::size_t second) {
    out.side_a.push_back(group[pixel]);
    out.side_b.push_back(group[neighbour]);
    out.leaf_a.push_back(leaf[pixel]);
    out.leaf_b.push_back(leaf[neighbour]);
    const float za = xyz[3 * pixel + 2], zb = xyz[3 * neighbour + 2];
    out.meets.push_back(std::fabs(za - zb) <= continuous_step * (za < zb ? za : zb));  // NaN: never
    out.measured.push_back(std::isfinite(za) && std::isfinite(zb));
    const float* n1 = normals + 3 * first;
    const float* n2 = normals + 3 * second;
    const float* x1 = xyz + 3 * first;
    const float* x2 = xyz + 3 * second;
    float convexity = (n1[0] - n2[0]) * (x1[0] - x2[0]);
    convexity += (n1[1] - n2[1]) * (x1[1] - x2[1]);
    convexity += (n1[2] - n2[2]) * (x1[2] - x2[2]);
    float alignment = n1[0] * n2[0];
    alignment += n1[1] * n2[1];
    alignment += n1[2] * n2[2];
    out.convex.push_back(convexity > 0 || static_cast<double>(alignment) >= flat_cos);
    out.oriented.push_back(std::isfinite(convexity));
  };
  const std::size_t r = static_cast<std::size_t>(reach);
  for (std::size_t row = 0; row < h; ++row)  // (row, c) | (row, c + 1), raster order
    for (std::size_t c = 0; c + 1 < w; ++c) {
      const std::size_t p = row * w + c;
      if (group[p] != group[p + 1])
        add(p, p + 1, row * w + (c + 1 > r ? c + 1 - r : 0), row * w + (c + r < w - 1 ? c + r : w - 1));
    }
  for (std::size_t row = 0; row + 1 < h; ++row)  // (row, c) above (row + 1, c), raster order
    for (std::size_t c = 0; c < w; ++c) {
      const std::size_t p = row * w + c;
      if (group[p] != group[p + w])
        add(p, p + w, (row + 1 > r ? row + 1 - r : 0) * w + c, (row + r < h - 1 ? row + r : h - 1) * w + c);
    }
  return -1;
}

} // namespace scenecut
