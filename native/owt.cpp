// higra's mean_pb_hierarchy (watershed, oriented re-weighting, average-linkage merging) called from
// our core so that it runs with the GIL released: higra's own bindings hold it, which serialised
// the hierarchy stage of concurrent frames (SceneCut.stream). Same header code, so the same result.
#include "owt.hpp"

#include <mutex>
#include <stdexcept>

#include "higra/image/hierarchy_mean_pb.hpp"

namespace scenecut {

namespace {
template <typename Rag>
RegionAdjacency export_rag(const Rag& rag) {
  RegionAdjacency out;
  out.vertex_map.assign(rag.vertex_map.begin(), rag.vertex_map.end());
  out.edge_map.assign(rag.edge_map.begin(), rag.edge_map.end());
  out.rag_vertices = static_cast<std::int64_t>(hg::num_vertices(rag.rag));
  const std::size_t n_rag_edges = hg::num_edges(rag.rag);
  out.rag_sources.resize(n_rag_edges);
  out.rag_targets.resize(n_rag_edges);
  for (std::size_t i = 0; i < n_rag_edges; ++i) {
    const auto e = hg::edge_from_index(i, rag.rag);
    out.rag_sources[i] = static_cast<std::int64_t>(hg::source(e, rag.rag));
    out.rag_targets[i] = static_cast<std::int64_t>(hg::target(e, rag.rag));
  }
  return out;
}

// higra's binary partition tree keeps its Fibonacci heap's nodes in one process-wide pool that is
// not thread-safe (structure/fibonacci_heap.hpp): concurrent merges crashed. The merging takes
// turns; the watershed and its oriented re-weighting, most of the call, run concurrently.
std::mutex heap_pool_mutex;
// The grid graph of the last shape, per thread: building it costs about a fifth of the call (one
// adjacency list per pixel), and every frame of a stream has the same shape.
struct CachedGrid {
  int height = 0, width = 0;
  hg::ugraph graph;
};
thread_local CachedGrid cached_grid;

hg::embedding_grid_2d grid(int height, int width) {
  if (height < 1 || width < 1) throw std::invalid_argument("the grid must not be empty");
  return hg::embedding_grid_2d({static_cast<hg::index_t>(height), static_cast<hg::index_t>(width)});
}
} // namespace

MeanPbHierarchy mean_pb_hierarchy(int height, int width, const double* edge_weights, const double* edge_orientations) {
  const auto embedding = grid(height, width);
  if (cached_grid.height != height || cached_grid.width != width) {
    cached_grid.graph = hg::get_4_adjacency_graph(embedding);
    cached_grid.height = height;
    cached_grid.width = width;
  }
  const auto& graph = cached_grid.graph;
  const std::size_t n_edges = hg::num_edges(graph);
  const std::vector<std::size_t> shape = {n_edges};
  auto weights = xt::adapt(edge_weights, n_edges, xt::no_ownership(), shape);
  auto orientations = xt::adapt(edge_orientations, n_edges, xt::no_ownership(), shape);
  // The body of hg::mean_pb_hierarchy (image/hierarchy_mean_pb.hpp), with only the merging locked.
  auto [rag, rag_edge_weights] = hg::oriented_watershed(graph, embedding, weights, orientations);
  auto rag_edge_length = hg::rag_accumulate(rag.edge_map, weights, hg::accumulator_counter());
  MeanPbHierarchy out;
  {
    std::lock_guard<std::mutex> lock(heap_pool_mutex);
    auto merged = hg::binary_partition_tree_average_linkage(rag.rag, rag_edge_weights, rag_edge_length);
    out.parents.assign(merged.tree.parents().begin(), merged.tree.parents().end());
    out.altitudes.assign(merged.altitudes.begin(), merged.altitudes.end());
  }
  out.rag = export_rag(rag);
  return out;
}

} // namespace scenecut
