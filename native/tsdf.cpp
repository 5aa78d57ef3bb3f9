// The voxel work of a fused map, on an Open3D VoxelBlockGrid's own buffers (numpy views of its attributes):
//
// * frame_blocks: the blocks a frame integrates, as VoxelMap.frame_blocks samples them (numpy's float32
//   arithmetic, reproduced), duplicates removed by a bit per block of the frame's box;
// * integrate_tsdf: the TSDF integration, Open3D's arithmetic (IntegrateCPU in Open3D's
//   t/geometry/kernel/VoxelBlockGridImpl.h; tested against 0.20): the voxel (x, y, z) of block (X, Y, Z) is at
//   (X·r + x, Y·r + y, Z·r + z)·voxel_size; it is moved into the camera and projected in float32, reads the
//   depth of the pixel its projection falls in (truncated, not rounded), and, where the depth is valid and the
//   voxel no more than sdf_trunc behind it, takes the running mean of the truncated distance
//   min(d - z, sdf_trunc) / sdf_trunc and of the colour, weight +1. One difference: Open3D finds the colour
//   pixel by unprojecting the depth pixel and projecting it again, which in the first row or column can land
//   just outside the image and leave the colour out; here the colour is the depth pixel's. Open3D's CPU
//   kernel spends ~40 ns per voxel on its generic indexers and one parallel task per voxel; this one walks
//   the voxels block by block, a contiguous range of the blocks per thread;
// * ray_labels: the labels a frame's points meet along their rays (VoxelMap.labels_at without corners),
//   through the frame's dense block table;
// * frame_points: a frame's labelled points in the world and their rays.
#include "scenecut_native.hpp"

#ifdef __FAST_MATH__
#error "tsdf.cpp reproduces Open3D's and numpy's float arithmetic: build it without -ffast-math"
#endif

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace scenecut {

namespace {

// floor(a / b) for b > 0.
template <typename Int>
Int floor_div(Int a, Int b) { return (a >= 0 ? a : a - (b - 1)) / b; }

// x rounded to the nearest integer, halves to even (numpy's rint): adding and taking away 1.5 · 2**52 (float64,
// |x| < 2**51) or 1.5 · 2**23 (float32, |x| < 2**22) leaves no fraction bits; a call of std::nearbyint costs
// more than the rest of a voxel look-up.
inline double round_even(double x) {
  constexpr double kShift = 6755399441055744.0;
  return (x + kShift) - kShift;
}
inline float round_even(float x) {
  constexpr float kShift = 12582912.0f;
  return (x + kShift) - kShift;
}

// One voxel's update (Open3D's arithmetic): the voxel at world (x, y, z) projects into the depth image; where the
// depth is valid and the voxel no more than sdf_trunc behind it, the running means of the truncated distance and of
// the colour take it in and the weight grows by one.
struct VoxelUpdate {
  const TsdfVolume& volume;
  const DepthFrame& frame;
  float e[3][4];
  float fx, fy, cx, cy, max_u, max_v, trunc;

  VoxelUpdate(const TsdfVolume& v, const DepthFrame& f) : volume(v), frame(f) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 4; ++j) e[i][j] = static_cast<float>(frame.world_to_camera[i * 4 + j]);
    fx = static_cast<float>(frame.intrinsic[0]), fy = static_cast<float>(frame.intrinsic[1]);
    cx = static_cast<float>(frame.intrinsic[2]), cy = static_cast<float>(frame.intrinsic[3]);
    max_u = static_cast<float>(frame.width) - 1.0f, max_v = static_cast<float>(frame.height) - 1.0f;
    trunc = frame.sdf_trunc;
  }

  // The colour's running mean at a voxel of weight `weight` (before the update).
  void color(std::int64_t voxel, std::int64_t pixel, float weight, float inv_sum) const {
    if (!volume.color || !frame.color) return;
    float* color = volume.color + 3 * voxel;
    const std::uint8_t* rgb = frame.color + 3 * pixel;
    for (int c = 0; c < 3; ++c) color[c] = (weight * color[c] + static_cast<float>(rgb[c])) * inv_sum;
  }

  void scalar(std::int64_t voxel, float x, float y, float z) const {
    const float zc = x * e[2][0] + y * e[2][1] + z * e[2][2] + e[2][3];
    if (!(zc > 0)) return;
    const float xc = x * e[0][0] + y * e[0][1] + z * e[0][2] + e[0][3];
    const float yc = x * e[1][0] + y * e[1][1] + z * e[1][2] + e[1][3];
    const float inv_z = 1.0f / zc;
    const float u = fx * xc * inv_z + cx, v = fy * yc * inv_z + cy;
    if (!(u >= 0 && v >= 0 && u <= max_u && v <= max_v)) return;
    const std::int64_t pixel = static_cast<std::int64_t>(static_cast<int>(v)) * frame.width + static_cast<int>(u);
    const float depth = frame.depth[pixel];
    const float sdf = depth - zc;
    if (!(depth > 0) || depth > frame.depth_max || sdf < -trunc) return;
    const float tsdf = (sdf < trunc ? sdf : trunc) / trunc;
    const float weight = volume.weight[voxel];
    const float inv_sum = 1.0f / (weight + 1);
    volume.tsdf[voxel] = (weight * volume.tsdf[voxel] + tsdf) * inv_sum;
    color(voxel, pixel, weight, inv_sum);
    volume.weight[voxel] = weight + 1;
  }

  // Four voxels in a row along x (world x, x + voxel, ...), each lane the scalar update's float operations in the
  // scalar's order (so the same results), without branches on the data but for the colour.
  typedef float v4f __attribute__((vector_size(16)));
  typedef std::int32_t v4i __attribute__((vector_size(16)));

  void four(std::int64_t voxel, const v4f& x, float y, float z) const {
    const v4f zc = x * e[2][0] + y * e[2][1] + z * e[2][2] + e[2][3];
    const v4f xc = x * e[0][0] + y * e[0][1] + z * e[0][2] + e[0][3];
    const v4f yc = x * e[1][0] + y * e[1][1] + z * e[1][2] + e[1][3];
    const v4i front = zc > 0;
    const v4f one = {1.0f, 1.0f, 1.0f, 1.0f}, zero = {0.0f, 0.0f, 0.0f, 0.0f};
    const v4f inv_z = one / (front ? zc : one);
    const v4f u = fx * xc * inv_z + cx, v = fy * yc * inv_z + cy;
    const v4i inside = front & (u >= 0) & (v >= 0) & (u <= max_u) & (v <= max_v);
    const v4i col = __builtin_convertvector(inside ? u : zero, v4i), row = __builtin_convertvector(inside ? v : zero, v4i);
    std::int64_t pixel[4];
    v4f depth;
    for (int k = 0; k < 4; ++k) {
      pixel[k] = static_cast<std::int64_t>(row[k]) * frame.width + col[k];
      depth[k] = frame.depth[pixel[k]];
    }
    const v4f sdf = depth - zc;
    const v4i update = inside & (depth > 0) & ~(depth > frame.depth_max) & ~(sdf < -trunc);
    if (!(update[0] | update[1] | update[2] | update[3])) return;
    const v4f tsdf = (sdf < trunc ? sdf : trunc) / trunc;
    v4f weight, old;
    std::memcpy(&weight, volume.weight + voxel, sizeof weight);
    std::memcpy(&old, volume.tsdf + voxel, sizeof old);
    const v4f inv_sum = one / (weight + 1);
    const v4f mean = update ? (weight * old + tsdf) * inv_sum : old;
    const v4f grown = update ? weight + 1 : weight;
    std::memcpy(volume.tsdf + voxel, &mean, sizeof mean);
    std::memcpy(volume.weight + voxel, &grown, sizeof grown);
    if (!volume.color || !frame.color) return;
    // the four voxels' twelve interleaved channels (r0 g0 b0 r1 | g1 b1 r2 g2 | b2 r3 g3 b3) as three vectors, and
    // each channel's voxel (lane) in them
    static const v4i kLanes[3] = {{0, 0, 0, 1}, {1, 1, 2, 2}, {2, 3, 3, 3}};
    float* channels = volume.color + 3 * voxel;
    for (int part = 0; part < 3; ++part) {
      v4f stored, rgb;
      std::memcpy(&stored, channels + 4 * part, sizeof stored);
      for (int k = 0; k < 4; ++k) {
        const int j = 4 * part + k;  // channel j % 3 of voxel j / 3
        rgb[k] = static_cast<float>(frame.color[3 * pixel[j / 3] + j % 3]);
      }
      const v4i lanes = kLanes[part];
      const v4f w = __builtin_shuffle(weight, lanes), inv = __builtin_shuffle(inv_sum, lanes);
      const v4f mixed = __builtin_shuffle(update, lanes) ? (w * stored + rgb) * inv : stored;
      std::memcpy(channels + 4 * part, &mixed, sizeof mixed);
    }
  }
};

void integrate_range(const TsdfVolume& volume, const std::int32_t* keys, const std::int64_t* index,
                     const std::uint8_t* fresh, std::int64_t begin, std::int64_t end, const DepthFrame& frame) {
  const int r = volume.resolution;
  const std::int64_t r3 = static_cast<std::int64_t>(r) * r * r;
  const VoxelUpdate update(volume, frame);
  const float scale = volume.voxel_size;
  for (std::int64_t b = begin; b < end; ++b) {
    const std::int64_t base = index[b] * r3;
    if (fresh && fresh[b]) {  // a block just allocated: Open3D does not promise zeroed buffers
      std::fill(volume.tsdf + base, volume.tsdf + base + r3, 0.0f);
      std::fill(volume.weight + base, volume.weight + base + r3, 0.0f);
      if (volume.color) std::fill(volume.color + 3 * base, volume.color + 3 * (base + r3), 0.0f);
    }
    const int x0 = keys[3 * b] * r, y0 = keys[3 * b + 1] * r, z0 = keys[3 * b + 2] * r;
    for (int zv = 0; zv < r; ++zv) {
      const float z = static_cast<float>(z0 + zv) * scale;
      for (int yv = 0; yv < r; ++yv) {
        const float y = static_cast<float>(y0 + yv) * scale;
        const std::int64_t row = base + (zv * r + yv) * r;
        int xv = 0;
        for (; xv + 4 <= r; xv += 4) {
          const VoxelUpdate::v4f x = {static_cast<float>(x0 + xv) * scale, static_cast<float>(x0 + xv + 1) * scale,
                                      static_cast<float>(x0 + xv + 2) * scale, static_cast<float>(x0 + xv + 3) * scale};
          update.four(row + xv, x, y, z);
        }
        for (; xv < r; ++xv) update.scalar(row + xv, static_cast<float>(x0 + xv) * scale, y, z);
      }
    }
  }
}

} // namespace

void integrate_tsdf(const TsdfVolume& volume, const std::int32_t* keys, const std::int64_t* index,
                    const std::uint8_t* fresh, std::int64_t n_blocks, const DepthFrame& frame, int threads) {
  const std::int64_t parts = std::max<std::int64_t>(1, std::min<std::int64_t>(threads, n_blocks / 256));
  std::vector<std::thread> workers;
  for (std::int64_t p = 1; p < parts; ++p)
    workers.emplace_back(integrate_range, std::cref(volume), keys, index, fresh, n_blocks * p / parts,
                         n_blocks * (p + 1) / parts, std::cref(frame));
  integrate_range(volume, keys, index, fresh, 0, n_blocks / parts, frame);
  for (auto& worker : workers) worker.join();
}

namespace {

// Flat index (buffer index · r³ + (z·r + y)·r + x) of the voxel nearest a world point, as numpy computes it in
// VoxelMap.flat_of (rint(p / voxel_size), then floor division by r); -1 where the block is unallocated,
// kOutside where it lies outside the table's box.
constexpr std::int64_t kOutside = -2;

std::int64_t flat_of(const VoxelLabels& voxels, const BlockTable& table, double x, double y, double z) {
  const int r = voxels.resolution;
  const double p[3] = {x, y, z};
  std::int64_t block[3], local[3];
  for (int a = 0; a < 3; ++a) {
    const auto v = static_cast<std::int64_t>(round_even(p[a] / voxels.voxel_size));
    block[a] = floor_div<std::int64_t>(v, r) - table.lo[a];
    local[a] = v - (block[a] + table.lo[a]) * r;
    if (block[a] < 0 || block[a] >= table.dims[a]) return kOutside;
  }
  const std::int32_t index = table.index[(block[0] * table.dims[1] + block[1]) * table.dims[2] + block[2]];
  if (index >= voxels.capacity)
    throw std::invalid_argument("the block table holds buffer index " + std::to_string(index) +
                                ", beyond the grid's capacity " + std::to_string(voxels.capacity));
  const std::int64_t flat = static_cast<std::int64_t>(index) * r * r * r + (local[2] * r + local[1]) * r + local[0];
  return index < 0 ? -1 : flat;
}

// The label a read of the voxel at `flat` answers: -1 outside the table's box, else the voxel's label, 0 if it is
// unallocated or has none or no support left (VoxelMap.labels_at's reading). Without branches on the data: a
// mispredicted branch discards the reads the core had started for the points after it.
std::int32_t answer_of(const VoxelLabels& voxels, std::int64_t flat) {
  const std::int64_t at = flat >= 0 ? flat : 0;
  const std::int32_t votes = voxels.votes[at], label = voxels.label[at];
  return flat == kOutside ? -1 : (flat >= 0 && votes > 0 ? label : 0);
}

} // namespace

void ray_labels(const VoxelLabels& voxels, const BlockTable& table, const double* points, const double* rays,
                std::int64_t n, int reach, std::int64_t* flat_out, std::int32_t* label_out) {
  // one pass per distance along the rays (0, then ±1, ±2, ... ±reach, in front before behind) over the points
  // still unanswered: an allocated voxel without a label reads on along its ray; the first answer stands
  std::vector<std::int64_t> open;
  for (std::int64_t i = 0; i < n; ++i) {
    const double* p = points + 3 * i;
    flat_out[i] = flat_of(voxels, table, p[0], p[1], p[2]);
  }
  for (std::int64_t i = 0; i < n; ++i) label_out[i] = answer_of(voxels, flat_out[i]);
  if (reach > 0)
    for (std::int64_t i = 0; i < n; ++i)
      if (flat_out[i] >= 0 && label_out[i] == 0) open.push_back(i);
  std::vector<std::int64_t> along;
  for (int s = 1; !open.empty() && s <= reach; ++s) {
    for (int sign = 1; sign >= -1 && !open.empty(); sign -= 2) {
      const double step = static_cast<double>(sign * s) * voxels.voxel_size;
      along.resize(open.size());
      for (std::size_t j = 0; j < open.size(); ++j) {  // the voxels first, then their reads: these overlap
        const double* p = points + 3 * open[j];
        const double* ray = rays + 3 * open[j];
        along[j] = flat_of(voxels, table, p[0] + step * ray[0], p[1] + step * ray[1], p[2] + step * ray[2]);
      }
      std::size_t still = 0;
      for (std::size_t j = 0; j < open.size(); ++j) {
        const std::int32_t label = answer_of(voxels, along[j]);
        label_out[open[j]] = label;
        open[still] = open[j];  // kept while unanswered, without a branch
        still += label == 0;
      }
      open.resize(still);
    }
  }
}

FramePoints frame_points(const float* xyz, const std::int32_t* labels, int height, int width, int stride,
                         float depth_max, const double pose[12]) {
  FramePoints out;
  const std::size_t expected = static_cast<std::size_t>((height + stride - 1) / stride) * ((width + stride - 1) / stride);
  out.world.reserve(3 * expected), out.rays.reserve(3 * expected), out.labels.reserve(expected);
  for (int row = 0; row < height; row += stride) {
    for (int col = 0; col < width; col += stride) {
      const std::int64_t pixel = static_cast<std::int64_t>(row) * width + col;
      const float* p = xyz + 3 * pixel;
      if (!(labels[pixel] > 0 && p[2] <= depth_max)) continue;  // NaN: no depth
      const double x = p[0], y = p[1], z = p[2];
      double world[3], ray[3];
      for (int a = 0; a < 3; ++a) {
        world[a] = x * pose[4 * a] + y * pose[4 * a + 1] + z * pose[4 * a + 2] + pose[4 * a + 3];
        ray[a] = world[a] - pose[4 * a + 3];
      }
      const double norm = std::sqrt(ray[0] * ray[0] + ray[1] * ray[1] + ray[2] * ray[2]);
      for (int a = 0; a < 3; ++a) {
        out.world.push_back(world[a]);
        out.rays.push_back(ray[a] / norm);
      }
      out.labels.push_back(labels[pixel]);
    }
  }
  return out;
}

std::vector<std::int32_t> frame_blocks(const BlockSearch& search) {
  const int r = search.resolution, stride = search.stride;
  const float depth_max = search.depth_max;
  float rotation[3][3], translation[3];
  for (int a = 0; a < 3; ++a) {
    for (int j = 0; j < 3; ++j) rotation[a][j] = static_cast<float>(search.camera_to_world[a * 4 + j] / search.voxel_size);
    translation[a] = static_cast<float>(search.camera_to_world[a * 4 + 3] / search.voxel_size);
  }
  const std::int64_t rows = (search.height + stride - 1) / stride, cols = (search.width + stride - 1) / stride;
  std::vector<std::int32_t> coords;  // x, y, z of every sample's block
  coords.reserve(static_cast<std::size_t>(std::min<std::int64_t>(rows * cols * search.n_offsets * 3, 1 << 24)));
  std::int32_t lo[3] = {INT32_MAX, INT32_MAX, INT32_MAX}, hi[3] = {INT32_MIN, INT32_MIN, INT32_MIN};
  for (int row = 0; row < search.height; row += stride) {
    const float ray_y = static_cast<float>((static_cast<double>(row) - search.intrinsic[3]) / search.intrinsic[1]);
    for (int col = 0; col < search.width; col += stride) {
      const float z = search.depth[static_cast<std::int64_t>(row) * search.width + col];
      if (!(z > 0 && z <= depth_max)) continue;
      const float ray_x = static_cast<float>((static_cast<double>(col) - search.intrinsic[2]) / search.intrinsic[0]);
      float along[3];
      for (int a = 0; a < 3; ++a) along[a] = ray_x * rotation[a][0] + ray_y * rotation[a][1] + rotation[a][2];
      for (int k = 0; k < search.n_offsets; ++k) {
        const float t = std::min(std::max(z + search.offsets[k], 0.0f), depth_max);
        for (int a = 0; a < 3; ++a) {
          const float voxel = along[a] * t + translation[a];
          if (!(std::abs(voxel) < 4194304.0f))
            throw std::invalid_argument("the frame reaches 2**22 voxels or more from the origin (a pose or depth far out?)");
          // numpy's floor(rint(voxel) / r) in float32 is the integer floor division below 2**22
          const std::int32_t block = floor_div<std::int32_t>(static_cast<std::int32_t>(round_even(voxel)), r);
          lo[a] = std::min(lo[a], block);
          hi[a] = std::max(hi[a], block);
          coords.push_back(block);
        }
      }
    }
  }
  const std::size_t n = coords.size() / 3;
  if (!n) return {};
  std::int64_t dims[3];
  for (int a = 0; a < 3; ++a) dims[a] = static_cast<std::int64_t>(hi[a]) - lo[a] + 1;
  const std::int64_t cells = dims[0] * dims[1] * dims[2];
  auto code_of = [&](std::size_t i) {
    return ((coords[3 * i] - lo[0]) * dims[1] + (coords[3 * i + 1] - lo[1])) * dims[2] + (coords[3 * i + 2] - lo[2]);
  };
  std::vector<std::int64_t> codes;
  if (cells <= search.max_mark) {  // marking a dense box, one bit per block: faster than sorting when the box is small
    std::vector<std::uint64_t> mark(static_cast<std::size_t>((cells + 63) / 64), 0);
    for (std::size_t i = 0; i < n; ++i) {
      const std::int64_t code = code_of(i);
      mark[code >> 6] |= std::uint64_t(1) << (code & 63);
    }
    for (std::size_t w = 0; w < mark.size(); ++w)
      for (std::uint64_t bits = mark[w]; bits; bits &= bits - 1)
        codes.push_back(static_cast<std::int64_t>(w) * 64 + __builtin_ctzll(bits));
  } else {
    codes.resize(n);
    for (std::size_t i = 0; i < n; ++i) codes[i] = code_of(i);
    std::sort(codes.begin(), codes.end());
    codes.erase(std::unique(codes.begin(), codes.end()), codes.end());
  }
  std::vector<std::int32_t> blocks(3 * codes.size());
  for (std::size_t i = 0; i < codes.size(); ++i) {
    blocks[3 * i] = static_cast<std::int32_t>(codes[i] / (dims[1] * dims[2]) + lo[0]);
    blocks[3 * i + 1] = static_cast<std::int32_t>(codes[i] / dims[2] % dims[1] + lo[1]);
    blocks[3 * i + 2] = static_cast<std::int32_t>(codes[i] % dims[2] + lo[2]);
  }
  return blocks;
}

} // namespace scenecut
