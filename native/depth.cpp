// Per-pixel tests of a depth image.
#include "scenecut_native.hpp"

#include <cmath>
#include <vector>

namespace scenecut {

namespace {
// 1 where the depths a and b, both finite, step: |b − a| > min(s·a, s·b), each product rounded to float32.
inline std::uint8_t step(float a, float b, std::uint8_t finite_a, std::uint8_t finite_b, float s) {
  const float la = s * a, lb = s * b;
  return finite_a & finite_b & static_cast<std::uint8_t>(std::fabs(b - a) > (la < lb ? la : lb));
}
}  // namespace

void reliable_depth(const float* depth, int height, int width, float max_step, std::uint8_t* out) {
  const std::size_t w = static_cast<std::size_t>(width), pixels = static_cast<std::size_t>(height) * w;
  std::vector<std::uint8_t> finite(pixels), apart(pixels, 0), across(w);
  for (std::size_t i = 0; i < pixels; ++i) finite[i] = std::isfinite(depth[i]);
  // apart[i]: pixel i steps to a neighbour. Row pairs through a per-row buffer, so that each loop is a
  // plain vectorisable pass; then column pairs, row against the next.
  for (std::size_t row = 0; row < pixels; row += w) {
    const float* z = depth + row;
    const std::uint8_t* f = finite.data() + row;
    std::uint8_t* a = apart.data() + row;
    for (std::size_t c = 0; c + 1 < w; ++c) across[c] = step(z[c], z[c + 1], f[c], f[c + 1], max_step);
    for (std::size_t c = 0; c + 1 < w; ++c) a[c] |= across[c];
    for (std::size_t c = 1; c < w; ++c) a[c] |= across[c - 1];
    if (row + w < pixels) {
      std::uint8_t* below = a + w;
      for (std::size_t c = 0; c < w; ++c) {
        const std::uint8_t s = step(z[c], z[c + w], f[c], f[c + w], max_step);
        a[c] |= s;
        below[c] |= s;
      }
    }
  }
  for (std::size_t i = 0; i < pixels; ++i) out[i] = finite[i] & static_cast<std::uint8_t>(apart[i] ^ 1);
}

} // namespace scenecut
