// Core of scenecut3d._native, _pcl_methods and _pcd (modules of their own for the PCL libraries
// they link): PCL work on organized clouds, free of Python.
//
// Each operation is split in two phases so that the Python bindings can copy the numpy inputs
// while holding the GIL (make_*_cloud) and run everything else with the GIL released. No function
// here touches Python objects; all of them are reentrant (no global or static mutable state), so
// several threads may run them at once on different inputs.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <pcl/PCLPointCloud2.h>
#include <pcl/point_cloud.h>
#include <pcl/PointIndices.h>
#include <pcl/point_types.h>

namespace scenecut {

using XYZCloud = pcl::PointCloud<pcl::PointXYZ>;
using RGBCloud = pcl::PointCloud<pcl::PointXYZRGBA>;
using NormalCloud = pcl::PointCloud<pcl::Normal>;

// ---- input conversion (clouds.cpp) ---------------------------------------------------------------
// Copy an H×W×3 float32 buffer into an organized cloud. A point with any non-finite coordinate
// becomes (NaN, NaN, NaN): PCL tests validity on different coordinates in different places. So does
// one with a coordinate beyond 10⁶ m, where PCL's plane and cluster code overflows.
XYZCloud::Ptr make_xyz_cloud(const float* xyz, int height, int width);
// The same with colour (rgb: H×W×3 uint8).
RGBCloud::Ptr make_rgb_cloud(const float* xyz, const std::uint8_t* rgb, int height, int width);
// H×W×3 float32 normals, normalised; zero or non-finite ones NaN (curvature set to 0: no consumer here reads it).
NormalCloud::Ptr make_normal_cloud(const float* normals, int height, int width);

// ---- 1. integral-image normals (normals.cpp) -----------------------------------------------------
enum class NormalMethod { Covariance, Average3DGradient, AverageDepthChange, Simple3DGradient };

// Writes H×W×3 normals and H×W curvature (NaN where undefined). `cloud` may be modified (points
// for which PCL's depth-dependent window would leave its integral image are set to NaN). `threads`
// bands of rows are estimated at once; the result does not depend on their number.
void integral_normals(XYZCloud& cloud, float max_depth_change_factor, float normal_smoothing_size,
                      NormalMethod method, int threads, float* normals_out, float* curvature_out);

// ---- 2. region moments (moments.cpp) -------------------------------------------------------------
struct MomentsOut {
  std::int64_t* count;   // [R]
  double* sum_x;         // [R,3]
  double* sum_xx;        // [R,3,3]
  std::int64_t* count_n; // [R]
  double* sum_n;         // [R,3]
  double* sum_nn;        // [R,3,3]
  double* sum_c;         // [R,3]
  double* sum_cc;        // [R,3]
  double* sum_z3;        // [R]
  double* sum_image;     // [R,5]: Σu, Σv, Σu², Σuv, Σv² of the pixel coordinates
};

// One pass over the height × width pixels. Returns -1 on success, else the flat index of the first pixel whose
// label is neither -1 nor in [0, n_regions) (outputs are then unspecified). Every label is read
// once and checked before use, so a buffer mutated concurrently cannot cause an out-of-range write.
std::ptrdiff_t region_moments(const float* xyz, const float* normals, const float* colors,
                              const std::int32_t* labels, std::size_t height, std::size_t width,
                              std::int64_t n_regions, const MomentsOut& out);

// Per-segment table of a labelled frame (segmentation.assemble_segmentation), in one pass plus a
// counting sort. Segments are the labels 1 .. n; label 0 pixels count in pixel_count[0] only.
struct SegmentTableOut {
  std::int64_t* pixel_count;  // [n+1] pixels of each label
  std::int64_t* color_sum;    // [n+1,3] sums of the uint8 colour channels
  std::int64_t* box;          // [n,4] x0, y0, x1, y1 (ends exclusive) of the pixels of segment s at row s-1
  std::int64_t* point_start;  // [n+1] points of segment s at indices[point_start[s-1] : point_start[s]]
  std::int64_t* indices;      // [points] flat pixel index of every valid pixel labelled >= 1, grouped by label, raster order within
  double* sum_x;              // [n,3] float64 sums of the valid points, in raster order
  float* low;                 // [n,3] smallest coordinate of the valid points
  float* high;                // [n,3] largest
  double* plane_sq;           // [n] Σ (n·x + d)² over the valid points, for rows of planes[] that are finite (else 0)
  double* sum_z3;             // [n] Σ z³ over the valid points
};

// Zeroes, in place, the labels (1 + plane index; 0 none) of the pixels farther than max_distance from their
// plane (|n·x + d| in float32, the products summed in order: numpy's float32 einsum) or without a point.
// Returns -1, or the flat index of the first label outside [0, n_planes] (then nothing is changed).
std::ptrdiff_t keep_plane_inliers(std::int32_t* labels, const float* xyz, std::size_t pixels, const float* planes,
                                  std::int64_t n_planes, float max_distance);

// The labelling as segment_table reads it: every label and whether it has a point (label >= 1 and valid),
// copied as they are checked, so that a buffer changed while they are read cannot make the passes disagree.
struct SegmentPixels {
  std::vector<std::int32_t> label;
  std::vector<std::uint8_t> point;
  std::int64_t points = 0;  // the size of SegmentTableOut::indices
};

// Checks and copies the labels; -1, or the flat index of the first label outside [0, n_segments].
std::ptrdiff_t copy_segment_pixels(const std::int32_t* labels, const std::uint8_t* valid, std::size_t pixels,
                                   std::int64_t n_segments, SegmentPixels& copy);

// Fills the table from the checked copy. planes: [n,4] float64 (n·x + d = 0).
void segment_table(const SegmentPixels& pixels, const float* xyz, const std::uint8_t* color, const double* planes,
                   std::size_t height, std::size_t width, std::int64_t n_segments, const SegmentTableOut& out);

// ---- 3. organized edges (edges.cpp; scenecut3d._pcl_methods) ------------------------------------
constexpr int EDGE_NAN_BOUNDARY = 1;
constexpr int EDGE_OCCLUDING = 2;
constexpr int EDGE_OCCLUDED = 4;
constexpr int EDGE_HIGH_CURVATURE = 8;
constexpr int EDGE_RGB_CANNY = 16;
constexpr int EDGE_ALL = 31;

struct EdgeParams {
  float depth_discontinuity = 0.02f;
  int max_search_neighbors = 50;
  int edge_types = EDGE_ALL;
  float hc_canny_low = 0.4f;
  float hc_canny_high = 1.1f;
  float rgb_canny_low = 40.0f;
  float rgb_canny_high = 100.0f;
};

// Writes an H×W uint8 bitmask of EDGE_* values.
void organized_edges(const RGBCloud::ConstPtr& cloud, const NormalCloud::ConstPtr& normals,
                     const EdgeParams& params, std::uint8_t* out);

// ---- 4. organized planes (planes.cpp) and Trevor et al. organized connected components ----------
// (organized_segmentation.cpp; scenecut3d._pcl_methods)
struct PlaneParams {
  unsigned min_inliers = 1000;
  double angular_threshold_deg = 3.0;
  double distance_threshold = 0.02;
  double max_curvature = 0.001;
};

// The inliers of the planes OrganizedMultiPlaneSegmentation::segmentAndRefine finds.
std::vector<pcl::PointIndices> organized_planes(const XYZCloud::ConstPtr& cloud, const NormalCloud::ConstPtr& normals,
                                                const PlaneParams& params);
// Writes H×W int32 labels (0 none, 1..P) of those planes and returns their least-squares
// equations (n, d), |n| = 1, d >= 0; planes without inliers are skipped.
std::vector<std::array<double, 4>> plane_labels(const XYZCloud& cloud, const std::vector<pcl::PointIndices>& inliers,
                                                std::int32_t* labels_out);
// The least-squares plane (PCA in double) through the points, n·x + d = 0 with |n| = 1, d >= 0.
std::array<double, 4> fit_plane(const XYZCloud& cloud, const std::vector<int>& indices);

struct OCCParams {
  PlaneParams planes;
  float cluster_distance = 0.01f;
  unsigned min_cluster_size = 1000;
  unsigned large_plane_size = 10000;
};

// Writes H×W int32 labels (0 unassigned, 1..P planes, P+1.. objects) and returns the P plane
// equations (n, d) with n·x + d = 0, |n| = 1, d >= 0 (camera at the origin on the positive side).
std::vector<std::array<double, 4>> organized_connected_components(const XYZCloud::ConstPtr& cloud,
                                                                  const NormalCloud::ConstPtr& normals,
                                                                  const OCCParams& params,
                                                                  std::int32_t* labels_out);

// Which way PCL's EuclideanClusterComparator reads its "exclude labels" set, found by running it:
// true if a point whose label is in the set is *kept* (PCL 1.13 behaviour, despite the name).
bool euclidean_comparator_set_keeps_labels();

// ---- 5. LCCP on supervoxels (lccp.cpp; scenecut3d._pcl_methods) ---------------------------------
// Stein et al. 2014 on Papon et al. 2013 supervoxels. Defaults of PCL's example_lccp_segmentation,
// except the camera transform (voxels in x/z, y/z, log z), which SupervoxelClustering itself applies
// to organized clouds by default and the example leaves off.
struct LCCPParams {
  double voxel_resolution = 0.0075;   // m
  double seed_resolution = 0.03;      // m
  double color_importance = 0.0;
  double spatial_importance = 1.0;
  double normal_importance = 4.0;
  bool use_single_camera_transform = true;
  bool use_supervoxel_refinement = false;
  double concavity_tolerance_deg = 10.0;
  double smoothness_threshold = 0.1;
  unsigned min_segment_size = 0;      // supervoxels
  bool use_extended_convexity = false;
  bool use_sanity_criterion = false;
};

// Number of finite points of the cloud and their bounding box (min x, y, z, max x, y, z); with
// camera_transform, of the points as the supervoxel octree sees them (x/z, y/z, log z; NaN if z <= 0).
std::size_t finite_points(const RGBCloud& cloud, bool camera_transform, float bounds[6]);

// Writes H×W int32 LCCP segment labels and supervoxel labels of every pixel: 0 where the point is
// invalid or in no supervoxel, else 1..K in row-major order of the first pixel.
void lccp_segmentation(const RGBCloud::ConstPtr& cloud, const LCCPParams& params, std::int32_t* segments_out,
                       std::int32_t* supervoxels_out);

// ---- 6. PCD files (pcd_io.cpp; scenecut3d._pcd) -------------------------------------------------
struct PCDFile {
  pcl::PCLPointCloud2 cloud;  // fields, width, height, point_step and the packed points
  float origin[4];            // VIEWPOINT translation (x, y, z, 0)
  float orientation[4];       // VIEWPOINT rotation, quaternion (w, x, y, z)
};

// Reads any PCD file PCL reads (ascii, binary, binary_compressed; any fields). Throws
// std::invalid_argument naming the file when PCL cannot read it.
PCDFile read_pcd(const std::string& path);

// Writes an organized PointXYZRGBL cloud (xyz H×W×3, non-finite points written as NaN; rgb H×W×3;
// labels H×W) with PCL's PCDWriter, binary_compressed or binary; origin (x, y, z) and orientation
// (quaternion w, x, y, z) are the VIEWPOINT, the sensor's pose in the cloud's frame. Returns
// {0, ""} on success, else errno (0 if none) and PCL's message.
struct WriteError {
  int error_number;
  std::string message;
};
WriteError write_xyzrgbl_pcd(const std::string& path, const float* xyz, const std::uint8_t* rgb, const std::uint32_t* labels,
                             int height, int width, bool compressed, const float origin[3],
                             const float orientation[4]);

// ---- 7. TSDF integration (tsdf.cpp) -------------------------------------------------------------
// The buffers of an Open3D VoxelBlockGrid: per block (capacity of them) r³ voxels in x-fastest order,
// tsdf and weight one float each, color three (0-255) or null.
struct TsdfVolume {
  float* tsdf;
  float* weight;
  float* color;
  std::int64_t capacity;
  int resolution;
  float voxel_size;
};

struct DepthFrame {
  const float* depth;          // H×W metres, 0 (or NaN) where there is none
  const std::uint8_t* color;   // H×W×3, or null
  int height, width;
  double intrinsic[4];         // fx, fy, cx, cy
  double world_to_camera[12];  // rows of [R | t]
  float sdf_trunc, depth_max;  // metres
};

// Integrates the frame into the n_blocks blocks with coordinates keys (n×3) at buffer indices index
// (distinct, in [0, capacity)) as Open3D's VoxelBlockGrid.integrate does, on up to `threads` threads.
// fresh (n_blocks flags, or null): blocks whose TSDF, weight and colour are zeroed before they are integrated.
void integrate_tsdf(const TsdfVolume& volume, const std::int32_t* keys, const std::int64_t* index,
                    const std::uint8_t* fresh, std::int64_t n_blocks, const DepthFrame& frame, int threads);

// What VoxelMap.frame_blocks searches: a depth image (H×W float32 metres, 0 none) seen from camera_to_world
// (rows of [R | t]), sampled at every stride-th pixel in both directions, n_offsets depths along each ray around
// the pixel's (offsets, metres, added in float32 and clipped to [0, depth_max]).
struct BlockSearch {
  const float* depth;
  int height, width, stride;
  double intrinsic[4];         // fx, fy, cx, cy
  double camera_to_world[12];
  double voxel_size;
  int resolution;
  const float* offsets;
  int n_offsets;
  float depth_max;
  std::int64_t max_mark;       // largest box (in blocks) whose duplicates are removed by marking
};

// Block coordinates (x, y, z flattened, sorted by x, then y, then z, no duplicate) of the voxels
// (nearest centre) of every sample, in VoxelMap.frame_blocks's float32 arithmetic. Throws
// std::invalid_argument at a sample 2**22 voxels or more from the origin.
std::vector<std::int32_t> frame_blocks(const BlockSearch& search);

// The grid's label and votes channels ((capacity, r, r, r) int32) and a dense table of the buffer index
// (-1: unallocated) of every block in the box lo .. lo + dims - 1, x slowest.
struct VoxelLabels {
  const std::int32_t* label;
  const std::int32_t* votes;
  std::int64_t capacity;
  int resolution;
  double voxel_size;
};
struct BlockTable {
  const std::int32_t* index;
  std::int64_t lo[3], dims[3];
};

// For n world points: the flat index of each one's voxel (-1 unallocated, -2 outside the table's box) and the
// label it meets (VoxelMap.labels_at without corners): its voxel's, or, where that is allocated but unlabelled,
// the first labelled voxel at ±1, ±2, ... ±reach voxels along its unit ray; -1 where a voxel it reads lies
// outside the box (the caller asks the hash map). Throws std::invalid_argument at a table entry beyond the
// capacity.
void ray_labels(const VoxelLabels& voxels, const BlockTable& table, const double* points, const double* rays,
                std::int64_t n, int reach, std::int64_t* flat_out, std::int32_t* label_out);

// The labelled points of every stride-th pixel in both directions (label > 0, depth z <= depth_max in float32)
// moved to the world by a camera-to-world pose (float64, x·R[a][0] + y·R[a][1] + z·R[a][2] + t[a] in that
// order), their unit viewing rays ((p - t) / |p - t|, the norm as sqrt(dx² + dy² + dz²)) and labels, in raster
// order: InstanceMap's numpy arithmetic, in one pass.
struct FramePoints {
  std::vector<double> world, rays;
  std::vector<std::int32_t> labels;
};
FramePoints frame_points(const float* xyz, const std::int32_t* labels, int height, int width, int stride,
                         float depth_max, const double pose[12]);

// ---- 8. depth tests (depth.cpp) ----------------------------------------------------------------
// H×W flags (0/1) of the pixels with a finite depth that no 4-neighbour's finite depth differs from by more than
// max_step times the smaller of the two depths, in float32 (sensor.reliable_depth).
void reliable_depth(const float* depth, int height, int width, float max_step, std::uint8_t* out);

// ---- 9. contours between groups of leaves (contours.cpp) ----------------------------------------
// Every 4-neighbour pixel pair whose leaves (int32 H×W, in [0, n_leaves)) lie in different groups
// (group_of_leaf), row pairs then column pairs, each in raster order: its groups and leaves; whether
// the depths meet (|z₁ − z₂| <= continuous_step · min(z₁, z₂)) and both exist; and, from the normals
// and points `reach` pixels to either side (clamped to the image), whether they meet convexly
// ((n₁ − n₂)·(x₁ − x₂) > 0, or n₁·n₂ >= flat_cos) and whether that product is finite. float32 as numpy.
struct ContourPairs {
  std::vector<std::int64_t> side_a, side_b;
  std::vector<std::int32_t> leaf_a, leaf_b;
  std::vector<std::uint8_t> meets, measured, convex, oriented;
};
// Returns -1, or the flat index of the first pixel whose leaf is outside [0, n_leaves) (nothing written).
std::ptrdiff_t contour_pairs(const std::int32_t* leaf, const std::int64_t* group_of_leaf, std::int64_t n_leaves,
                             const float* normals, const float* xyz, int height, int width, int reach,
                             float continuous_step, double flat_cos, ContourPairs& out);

} // namespace scenecut
