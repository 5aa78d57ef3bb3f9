// Per-region first and second moments of points, normals, colours and pixel coordinates, and Σz³,
// in one pass; and the per-segment table of a labelled frame.
#include "scenecut_native.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace scenecut {

namespace {
// Accumulator of one region; the symmetric 3×3 sums keep their 6 distinct entries
// (xx, xy, xz, yy, yz, zz).
struct Acc {
  std::int64_t count = 0, count_n = 0;
  double x[3] = {0, 0, 0}, xx[6] = {0, 0, 0, 0, 0, 0};
  double nrm[3] = {0, 0, 0}, nn[6] = {0, 0, 0, 0, 0, 0};
  double c[3] = {0, 0, 0}, cc[3] = {0, 0, 0};
  double z3 = 0, image[5] = {0, 0, 0, 0, 0};
};

inline void add_outer(double* s, double a, double b, double c) {
  s[0] += a * a; s[1] += a * b; s[2] += a * c;
  s[3] += b * b; s[4] += b * c; s[5] += c * c;
}

inline void write_sym(double* dst, const double* s) {
  dst[0] = s[0]; dst[1] = s[1]; dst[2] = s[2];
  dst[3] = s[1]; dst[4] = s[3]; dst[5] = s[4];
  dst[6] = s[2]; dst[7] = s[4]; dst[8] = s[5];
}
} // namespace

std::ptrdiff_t region_moments(const float* xyz, const float* normals, const float* colors,
                              const std::int32_t* labels, std::size_t height, std::size_t width,
                              std::int64_t n_regions, const MomentsOut& out) {
  std::vector<Acc> acc(static_cast<std::size_t>(n_regions));
  for (std::size_t v = 0; v < height; ++v) {
    for (std::size_t u = 0; u < width; ++u) {
      const std::size_t i = v * width + u;
      const std::int32_t label = labels[i];  // read once: checked value is the used value
      if (label == -1) continue;
      if (label < 0 || static_cast<std::int64_t>(label) >= n_regions) return static_cast<std::ptrdiff_t>(i);
      const float* p = xyz + 3 * i;
      const double x = p[0], y = p[1], z = p[2];
      if (!(std::isfinite(x) && std::isfinite(y) && std::isfinite(z))) continue;
      Acc& a = acc[static_cast<std::size_t>(label)];
      ++a.count;
      a.x[0] += x; a.x[1] += y; a.x[2] += z;
      add_outer(a.xx, x, y, z);
      a.z3 += z * z * z;
      const double du = static_cast<double>(u), dv = static_cast<double>(v);
      a.image[0] += du; a.image[1] += dv;
      a.image[2] += du * du; a.image[3] += du * dv; a.image[4] += dv * dv;
      const float* q = colors + 3 * i;
      const double r = q[0], g = q[1], b = q[2];
      a.c[0] += r; a.c[1] += g; a.c[2] += b;
      a.cc[0] += r * r; a.cc[1] += g * g; a.cc[2] += b * b;
      const float* m = normals + 3 * i;
      const double nx = m[0], ny = m[1], nz = m[2];
      if (std::isfinite(nx) && std::isfinite(ny) && std::isfinite(nz)) {
        ++a.count_n;
        a.nrm[0] += nx; a.nrm[1] += ny; a.nrm[2] += nz;
        add_outer(a.nn, nx, ny, nz);
      }
    }
  }
  for (std::size_t r = 0; r < acc.size(); ++r) {
    const Acc& a = acc[r];
    out.count[r] = a.count;
    out.count_n[r] = a.count_n;
    std::memcpy(out.sum_x + 3 * r, a.x, sizeof a.x);
    std::memcpy(out.sum_n + 3 * r, a.nrm, sizeof a.nrm);
    std::memcpy(out.sum_c + 3 * r, a.c, sizeof a.c);
    std::memcpy(out.sum_cc + 3 * r, a.cc, sizeof a.cc);
    out.sum_z3[r] = a.z3;
    std::memcpy(out.sum_image + 5 * r, a.image, sizeof a.image);
    write_sym(out.sum_xx + 9 * r, a.xx);
    write_sym(out.sum_nn + 9 * r, a.nn);
  }
  return -1;
}

std::ptrdiff_t copy_segment_pixels(const std::int32_t* labels, const std::uint8_t* valid, std::size_t pixels,
                                   std::int64_t n_segments, SegmentPixels& copy) {
  copy.label.resize(pixels);
  copy.point.resize(pixels);
  copy.points = 0;
  for (std::size_t i = 0; i < pixels; ++i) {
    const std::int32_t label = labels[i];  // each input read once: a buffer changed meanwhile cannot disagree
    if (label < 0 || static_cast<std::int64_t>(label) > n_segments) return static_cast<std::ptrdiff_t>(i);
    const bool point = (label > 0) & (valid[i] != 0);
    copy.label[i] = label;
    copy.point[i] = point;
    copy.points += point;
  }
  return -1;
}

void segment_table(const SegmentPixels& pixels, const float* xyz, const std::uint8_t* color, const double* planes,
                   std::size_t height, std::size_t width, std::int64_t n_segments, const SegmentTableOut& out) {
  const std::size_t n = static_cast<std::size_t>(n_segments);
  std::fill(out.pixel_count, out.pixel_count + n + 1, 0);
  std::fill(out.color_sum, out.color_sum + 3 * (n + 1), 0);
  std::fill(out.sum_x, out.sum_x + 3 * n, 0.0);
  std::fill(out.plane_sq, out.plane_sq + n, 0.0);
  std::fill(out.sum_z3, out.sum_z3 + n, 0.0);
  std::fill(out.low, out.low + 3 * n, std::numeric_limits<float>::infinity());
  std::fill(out.high, out.high + 3 * n, -std::numeric_limits<float>::infinity());
  for (std::size_t s = 0; s < n; ++s) {
    out.box[4 * s] = static_cast<std::int64_t>(width);
    out.box[4 * s + 1] = static_cast<std::int64_t>(height);
    out.box[4 * s + 2] = out.box[4 * s + 3] = 0;
  }
  std::vector<std::int64_t> points(n + 1, 0);  // valid points of each label
  for (std::size_t v = 0; v < height; ++v) {
    const std::int32_t* row = pixels.label.data() + v * width;
    for (std::size_t u = 0, end; u < width; u = end) {
      // A run of one label along the row, its sums carried in locals: stored to the outputs pixel by
      // pixel (which, as far as the compiler knows, may alias the inputs) it took 1.5 times as long.
      // They start from the segment's running sums and add pixel by pixel in raster order, so the
      // float64 sums are the same.
      const std::size_t label = static_cast<std::size_t>(row[u]);
      for (end = u + 1; end < width && static_cast<std::size_t>(row[end]) == label; ++end) {
      }
      const std::size_t first = v * width + u, last = v * width + end;
      out.pixel_count[label] += static_cast<std::int64_t>(end - u);
      std::int64_t* color_sum = out.color_sum + 3 * label;
      for (std::size_t i = first; i < last; ++i)
        for (int c = 0; c < 3; ++c) color_sum[c] += color[3 * i + c];
      if (label == 0) continue;
      const std::size_t s = label - 1;
      std::int64_t* box = out.box + 4 * s;
      box[0] = std::min<std::int64_t>(box[0], static_cast<std::int64_t>(u));
      box[1] = std::min<std::int64_t>(box[1], static_cast<std::int64_t>(v));
      box[2] = std::max<std::int64_t>(box[2], static_cast<std::int64_t>(end));
      box[3] = std::max<std::int64_t>(box[3], static_cast<std::int64_t>(v) + 1);
      double sum[3] = {out.sum_x[3 * s], out.sum_x[3 * s + 1], out.sum_x[3 * s + 2]};
      float low[3] = {out.low[3 * s], out.low[3 * s + 1], out.low[3 * s + 2]};
      float high[3] = {out.high[3 * s], out.high[3 * s + 1], out.high[3 * s + 2]};
      double z3 = out.sum_z3[s], plane_sq = out.plane_sq[s];
      const double* plane = planes + 4 * s;
      const bool has_plane = std::isfinite(plane[0]);
      std::int64_t run_points = 0;
      for (std::size_t i = first; i < last; ++i) {
        if (!pixels.point[i]) continue;
        ++run_points;
        const float* p = xyz + 3 * i;
        for (int a = 0; a < 3; ++a) {
          sum[a] += static_cast<double>(p[a]);
          low[a] = std::min(low[a], p[a]);
          high[a] = std::max(high[a], p[a]);
        }
        const double x = p[0], y = p[1], z = p[2];
        z3 += z * z * z;
        if (has_plane) {
          const double r = x * plane[0] + y * plane[1] + z * plane[2] + plane[3];
          plane_sq += r * r;
        }
      }
      points[label] += run_points;
      for (int a = 0; a < 3; ++a) {
        out.sum_x[3 * s + a] = sum[a];
        out.low[3 * s + a] = low[a];
        out.high[3 * s + a] = high[a];
      }
      out.sum_z3[s] = z3;
      out.plane_sq[s] = plane_sq;
    }
  }
  // Counting sort of the valid points by label, raster order kept within each label.
  out.point_start[0] = 0;
  for (std::size_t s = 1; s <= n; ++s) out.point_start[s] = out.point_start[s - 1] + points[s];
  std::vector<std::int64_t> next(out.point_start, out.point_start + n);
  for (std::size_t i = 0; i < height * width; ++i)
    if (pixels.point[i]) out.indices[next[static_cast<std::size_t>(pixels.label[i]) - 1]++] = static_cast<std::int64_t>(i);
}

std::ptrdiff_t keep_plane_inliers(std::int32_t* labels, const float* xyz, std::size_t pixels, const float* planes,
                                  std::int64_t n_planes, float max_distance) {
  for (std::size_t i = 0; i < pixels; ++i)
    if (labels[i] < 0 || static_cast<std::int64_t>(labels[i]) > n_planes) return static_cast<std::ptrdiff_t>(i);
  for (std::size_t i = 0; i < pixels; ++i) {
    const std::int32_t label = labels[i];  // read once and checked again: the buffer is the caller's
    if (label <= 0 || static_cast<std::int64_t>(label) > n_planes) continue;
    const float* plane = planes + 4 * (label - 1);
    const float* p = xyz + 3 * i;
    float distance = p[0] * plane[0];
    distance += p[1] * plane[1];
    distance += p[2] * plane[2];
    distance += plane[3];
    if (!(std::fabs(distance) <= max_distance)) labels[i] = 0;  // NaN (no point): no inlier
  }
  return -1;
}

} // namespace scenecut
