// Per-region first and second moments of points, normals, colours and pixel coordinates, and Σz³,
// in one pass.
#include "scenecut_native.hpp"

#include <cmath>
#include <cstring>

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

} // namespace scenecut
