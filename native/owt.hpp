// Oriented watershed + mean-boundary hierarchy (Arbeláez et al. 2011) by higra's own C++ (owt.cpp).
//
// Kept apart from scenecut_native.hpp: owt.cpp includes higra's headers (xtensor), not PCL's.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace scenecut {

// A region adjacency graph of the H×W grid's 4-adjacency graph (E = H(W-1) + (H-1)W grid edges).
struct RegionAdjacency {
  std::vector<std::int64_t> vertex_map;  // [H*W] region (rag vertex) of every pixel
  std::vector<std::int64_t> edge_map;    // [E] rag edge of every grid edge, -1 inside a region
  std::vector<std::int64_t> rag_sources, rag_targets;  // rag edges
  std::int64_t rag_vertices = 0;
};

struct MeanPbHierarchy {
  RegionAdjacency rag;                   // of the watershed regions, the tree's leaves
  std::vector<std::int64_t> parents;     // [K] tree parents (leaves 0..n_leaves-1, root last)
  std::vector<double> altitudes;         // [K]
};

// higra's mean_pb_hierarchy on the 4-adjacency graph of an H×W grid, from (H, W) boundary maps: the
// edge weights are higra.weight_graph(graph, strength, mean), the edge orientations
// higra.weight_graph(graph, orientation, source), both float64, computed by higra's formulas on the
// same edges. Touches no Python object: callers run it with the GIL released. It re-weights the
// watershed's contours on a second thread while it builds their region adjacency graph. Concurrent calls
// run their watersheds at the same time and take turns for the merging (a mutex: higra's binary partition
// tree uses a process-wide, non-thread-safe pool of heap nodes); they share one grid graph, of the last
// shape.
MeanPbHierarchy mean_pb_hierarchy_of_maps(int height, int width, const float* strength, const float* orientation);

} // namespace scenecut
