// higra's mean_pb_hierarchy (watershed, oriented re-weighting, average-linkage merging) called from
// our core so that it runs with the GIL released: higra's own bindings hold it, which serialised
// the hierarchy stage of concurrent frames (SceneCut.stream). The same higra functions on the same
// edges, and higra's formulas where a loop here replaces a generic pass of it, so the same result.
#include "owt.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <future>
#include <iterator>
#include <limits>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <utility>

#include "higra/graph.hpp"

namespace scenecut {
namespace {

// higra's 4-adjacency graph of a height × width grid (hg::get_4_adjacency_graph, an hg::ugraph) with
// its out-edges stored in one array instead of behind a std::function per edge: higra's watershed and
// region adjacency graph walk every pixel's out-edges, and on the ugraph that indirection took about
// half of the call. The ugraph's numbering follows from how higra builds it (hg::copy_graph of the
// implicit grid graph): pixels in raster order each add their edge to the right, then the one down, so a
// row above the last holds 2·width − 1 edges (right and down per pixel, down alone at the row's end) and
// the last row width − 1; and each pixel's out-edges come in higra's neighbour order (up, left, right,
// down). FlatGraph numbers the same edges the same way, so higra's algorithms (templates over the graph
// type) see the same graph and give the same result; the edges themselves are computed from the index.
class FlatGraph {
  struct OutEdge {
    std::int32_t target, index;
  };

 public:
  using vertex_descriptor = hg::index_t;
  using edge_index_t = hg::index_t;
  using edge_descriptor = hg::indexed_edge<vertex_descriptor, edge_index_t>;
  using vertex_iterator = hg::counting_iterator<vertex_descriptor>;
  using directed_category = hg::graph::undirected_tag;
  using edge_parallel_category = hg::graph::allow_parallel_edge_tag;
  using vertices_size_type = std::size_t;
  using edges_size_type = std::size_t;

  // The out-edges of one vertex, as the ugraph's iterator gives them: (vertex, neighbour, edge index).
  class out_edge_iterator {
   public:
    using iterator_category = std::forward_iterator_tag;
    using value_type = edge_descriptor;
    using difference_type = std::ptrdiff_t;
    using pointer = void;
    using reference = edge_descriptor;
    out_edge_iterator(vertex_descriptor source, const OutEdge* at) : source_(source), at_(at) {}
    edge_descriptor operator*() const { return edge_descriptor(source_, at_->target, at_->index); }
    out_edge_iterator& operator++() {
      ++at_;
      return *this;
    }
    bool operator==(const out_edge_iterator& other) const { return at_ == other.at_; }
    bool operator!=(const out_edge_iterator& other) const { return at_ != other.at_; }

   private:
    vertex_descriptor source_;
    const OutEdge* at_;
  };
  using in_edge_iterator = out_edge_iterator;

  FlatGraph(hg::index_t height, hg::index_t width) : height_(height), width_(width) {
    const hg::index_t n_edges = height * (width - 1) + (height - 1) * width;
    if (2 * n_edges > std::numeric_limits<std::int32_t>::max())
      throw std::invalid_argument("the grid has too many edges");
    n_edges_ = static_cast<std::size_t>(n_edges);
    out_begin_.reserve(height * width + 1);
    out_.reserve(2 * n_edges_);
    const auto add = [this](hg::index_t target, hg::index_t index) {
      out_.push_back({static_cast<std::int32_t>(target), static_cast<std::int32_t>(index)});
    };
    for (hg::index_t y = 0, v = 0; y < height; ++y) {
      for (hg::index_t x = 0; x < width; ++x, ++v) {
        out_begin_.push_back(static_cast<std::int32_t>(out_.size()));
        if (y > 0) add(v - width, down_edge(y - 1, x));
        if (x > 0) add(v - 1, right_edge(y, x - 1));
        if (x + 1 < width) add(v + 1, right_edge(y, x));
        if (y + 1 < height) add(v + width, down_edge(y, x));
      }
    }
    out_begin_.push_back(static_cast<std::int32_t>(out_.size()));
  }

  hg::index_t height() const { return height_; }
  hg::index_t width() const { return width_; }
  std::size_t num_vertices() const { return out_begin_.size() - 1; }
  std::size_t num_edges() const { return n_edges_; }
  // The edge of index i (the inverse of right_edge and down_edge). Returned const, so that higra's
  // `auto& e = edge_from_index(i, graph)` (fit_contour_2d) binds it.
  const edge_descriptor edge_from_index(edge_index_t i) const {
    const hg::index_t row_edges = 2 * width_ - 1, y = i / row_edges, r = i % row_edges;
    if (y + 1 == height_) {  // the last row: edges to the right only
      const hg::index_t v = y * width_ + r;
      return edge_descriptor(v, v + 1, i);
    }
    if (r == row_edges - 1) {  // down from the row's last pixel
      const hg::index_t v = y * width_ + width_ - 1;
      return edge_descriptor(v, v + width_, i);
    }
    const hg::index_t v = y * width_ + r / 2;
    return edge_descriptor(v, r % 2 == 0 ? v + 1 : v + width_, i);
  }
  std::pair<out_edge_iterator, out_edge_iterator> out_edges(vertex_descriptor v) const {
    return {out_edge_iterator(v, out_.data() + out_begin_[v]), out_edge_iterator(v, out_.data() + out_begin_[v + 1])};
  }

 private:
  // The index of the edge from pixel (y, x) to its right, and down, neighbour.
  hg::index_t right_edge(hg::index_t y, hg::index_t x) const {
    return y * (2 * width_ - 1) + (y + 1 < height_ ? 2 * x : x);
  }
  hg::index_t down_edge(hg::index_t y, hg::index_t x) const {
    return y * (2 * width_ - 1) + (std::min)(2 * x + 1, 2 * width_ - 2);
  }

  hg::index_t height_, width_;
  std::size_t n_edges_;
  std::vector<OutEdge> out_;                // every vertex's out-edges, in the ugraph's order
  std::vector<std::int32_t> out_begin_;     // [V+1] where each vertex's out-edges start in out_
};

// The free functions higra's templates call (found by argument-dependent lookup).
std::size_t num_vertices(const FlatGraph& g) { return g.num_vertices(); }
std::size_t num_edges(const FlatGraph& g) { return g.num_edges(); }
const FlatGraph::edge_descriptor edge_from_index(FlatGraph::edge_index_t i, const FlatGraph& g) { return g.edge_from_index(i); }
std::pair<FlatGraph::vertex_iterator, FlatGraph::vertex_iterator> vertices(const FlatGraph& g) {
  return {FlatGraph::vertex_iterator(0), FlatGraph::vertex_iterator(static_cast<hg::index_t>(g.num_vertices()))};
}
std::pair<FlatGraph::out_edge_iterator, FlatGraph::out_edge_iterator> out_edges(FlatGraph::vertex_descriptor v, const FlatGraph& g) {
  return g.out_edges(v);
}

// hg::graph_4_adjacency_2_khalimsky (image/graph_image.hpp) for the grid graph: the same array, without
// higra's generic point arithmetic and implicit-graph iteration (two fifths of fit_contour_2d, which
// finds this overload by argument-dependent lookup). Each edge (s, t), t > s, is written at the sum of
// its ends' grid coordinates (+ 1 with the extra border); with the extra border, its 1-faces take
// extra_border_value (unless 0); every 0-face then takes the largest of its 4-neighbours, in higra's
// neighbour order (up, left, right, down).
template <typename T, typename result_type = typename T::value_type>
hg::array_2d<result_type> graph_4_adjacency_2_khalimsky(const FlatGraph& graph, const hg::embedding_grid_2d& embedding,
                                                        const xt::xexpression<T>& xedge_weights,
                                                        bool add_extra_border = false, result_type extra_border_value = 0) {
  const auto& weight = xedge_weights.derived_cast();
  const hg::index_t height = embedding.shape()[0], width = embedding.shape()[1];
  const hg::index_t border = add_extra_border ? 1 : -1, shift = add_extra_border ? 1 : 0;
  const hg::index_t h = height * 2 + border, w = width * 2 + border;
  hg::array_2d<result_type> res = xt::zeros<result_type>({h, w});
  result_type* data = res.data();
  for (hg::index_t i = 0; i < static_cast<hg::index_t>(graph.num_edges()); ++i) {
    const auto e = graph.edge_from_index(i);
    const hg::index_t s = e.source, t = e.target;
    data[(t / width + s / width + shift) * w + (t % width + s % width + shift)] = weight(e.index);
  }
  if (add_extra_border && extra_border_value != 0) {
    for (hg::index_t x = 1; x < w; x += 2) data[x] = data[(h - 1) * w + x] = extra_border_value;
    for (hg::index_t y = 1; y < h; y += 2) data[y * w] = data[y * w + w - 1] = extra_border_value;
  }
  const hg::index_t y0 = add_extra_border ? 0 : 1, y1 = add_extra_border ? h : h - 1;
  const hg::index_t x0 = add_extra_border ? 0 : 1, x1 = add_extra_border ? w : w - 1;
  for (hg::index_t y = y0; y < y1; y += 2) {
    for (hg::index_t x = x0; x < x1; x += 2) {
      result_type max_v = std::numeric_limits<result_type>::lowest();
      if (y > 0) max_v = (std::max)(max_v, data[(y - 1) * w + x]);
      if (x > 0) max_v = (std::max)(max_v, data[y * w + x - 1]);
      if (x + 1 < w) max_v = (std::max)(max_v, data[y * w + x + 1]);
      if (y + 1 < h) max_v = (std::max)(max_v, data[(y + 1) * w + x]);
      data[y * w + x] = max_v;
    }
  }
  return res;
}

}  // namespace
}  // namespace scenecut

namespace hg::graph {
template <>
struct graph_traits<scenecut::FlatGraph> {
  using G = scenecut::FlatGraph;
  using vertex_descriptor = G::vertex_descriptor;
  using edge_descriptor = G::edge_descriptor;
  using edge_index = G::edge_index_t;
  using vertex_iterator = G::vertex_iterator;
  using out_edge_iterator = G::out_edge_iterator;
  using in_edge_iterator = G::in_edge_iterator;
  using directed_category = G::directed_category;
  using edge_parallel_category = G::edge_parallel_category;
  using vertices_size_type = G::vertices_size_type;
  using edges_size_type = G::edges_size_type;
};
}  // namespace hg::graph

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
// The grid graph of the last shape, one for all threads (read only once built): every frame of a
// stream has the same shape. At the working resolution (320×240) it holds 2.8 MB; a copy per thread,
// every edge stored, held 6.7 MB each.
std::mutex last_grid_mutex;
std::shared_ptr<const FlatGraph> last_grid;

hg::embedding_grid_2d grid(int height, int width) {
  if (height < 1 || width < 1) throw std::invalid_argument("the grid must not be empty");
  return hg::embedding_grid_2d({static_cast<hg::index_t>(height), static_cast<hg::index_t>(width)});
}
} // namespace

namespace {
std::shared_ptr<const FlatGraph> grid_graph(int height, int width) {
  std::lock_guard<std::mutex> lock(last_grid_mutex);
  if (!last_grid || last_grid->height() != height || last_grid->width() != width)
    last_grid = std::make_shared<const FlatGraph>(height, width);
  return last_grid;
}

// hg::weight_graph(graph, vertex_weights, f) for the weighting functions used here, in one loop over the
// edges: higra's calls a std::function per edge (a seventh of the call). weight(s, t) is higra's
// formula for f, so the float64 weights are the same.
template <typename Weight>
hg::array_1d<double> weight_edges(const FlatGraph& graph, Weight weight) {
  auto result = hg::array_1d<double>::from_shape({graph.num_edges()});
  for (hg::index_t i = 0; i < static_cast<hg::index_t>(graph.num_edges()); ++i) {
    const auto e = graph.edge_from_index(i);
    result(i) = weight(e.source, e.target);
  }
  return result;
}

// The oriented watershed transform's edge weights (Arbeláez et al., TPAMI 2011, Sec. 4.1): the watershed
// contours, fitted by straight segments (higra's fit_contour_2d and subdivide), and each contour edge
// weighted by w(e) |cos(θ(e) − π/2 − θ(segment))|, θ(e) the boundary orientation, the largest over the
// segments that hold it (0 off the contours). hg::oriented_watershed's re-weighting, in its order and types.
template <typename Weights, typename Orientations, typename Labels>
auto oriented_weights(const FlatGraph& graph, const hg::embedding_grid_2d& embedding, const Weights& weights,
                      const Orientations& orientations, const Labels& watershed_labels) {
  using value_t = typename Weights::value_type;
  constexpr double pi = xt::numeric_constants<double>::PI, half_pi = xt::numeric_constants<double>::PI_2;
  // hg::weight_functions::L0 of the labels: 0 inside a region, 1 across.
  auto contours = hg::fit_contour_2d(graph, embedding, weight_edges(graph, [&](hg::index_t s, hg::index_t t) {
    return watershed_labels(s) == watershed_labels(t) ? 0.0 : 1.0;
  }));
  contours.subdivide();
  hg::array_1d<value_t> oriented = xt::zeros<value_t>({graph.num_edges()});
  for (auto& polyline : contours) {
    for (auto& segment : polyline) {
      const auto segment_orientation = std::fmod(segment.angle(), pi);
      for (auto element : segment) {
        const auto e = element.first;
        const auto weight = weights(e) * std::abs(std::cos(orientations(e) - half_pi - segment_orientation));
        if (weight > oriented(e)) oriented(e) = static_cast<value_t>(weight);
      }
    }
  }
  return oriented;
}

// hg::rag_accumulate of the re-weighted contours with accumulator_mean and of the grid edges with
// accumulator_counter, in one loop instead of higra's two generic passes: each region adjacency edge's
// float64 sum of its grid edges' weights in edge order, divided by their count (kept 0 without any), and
// that count, as higra computes them.
std::pair<hg::array_1d<double>, hg::array_1d<double>> rag_mean_and_length(const hg::array_1d<hg::index_t>& edge_map,
                                                                          const hg::array_1d<double>& weights) {
  const hg::index_t* rag_edge = edge_map.data();
  const std::size_t n_edges = edge_map.size();
  hg::index_t size = 0;  // higra's xt::amax(edge_map) + 1
  for (std::size_t i = 0; i < n_edges; ++i) size = std::max(size, rag_edge[i] + 1);
  hg::array_1d<double> mean = xt::zeros<double>({static_cast<std::size_t>(size)});
  hg::array_1d<double> length = xt::zeros<double>({static_cast<std::size_t>(size)});
  for (std::size_t i = 0; i < n_edges; ++i) {
    if (rag_edge[i] == hg::invalid_index) continue;
    mean.data()[rag_edge[i]] += weights.data()[i];
    length.data()[rag_edge[i]] += 1;
  }
  for (hg::index_t r = 0; r < size; ++r)
    if (length(r) != 0) mean(r) /= length(r);
  return {std::move(mean), std::move(length)};
}

// hg::mean_pb_hierarchy (image/hierarchy_mean_pb.hpp): the oriented watershed, then average-linkage merging
// of its regions. The region adjacency graph and the contours' re-weighting both need only the watershed
// labels, so they run on two threads (together about half of the call); only the merging is locked.
template <typename Weights, typename Orientations>
MeanPbHierarchy mean_pb(const FlatGraph& graph, const hg::embedding_grid_2d& embedding, const Weights& weights,
                        const Orientations& orientations) {
  const auto watershed_labels = hg::labelisation_watershed(graph, weights);
  auto reweighting = std::async(std::launch::async, [&] {
    return oriented_weights(graph, embedding, weights, orientations, watershed_labels);
  });  // joined before watershed_labels is destroyed, even if the line below throws
  auto rag = hg::make_region_adjacency_graph_from_labelisation(graph, watershed_labels);
  const auto [rag_edge_weights, rag_edge_length] = rag_mean_and_length(rag.edge_map, reweighting.get());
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
} // namespace

MeanPbHierarchy mean_pb_hierarchy_of_maps(int height, int width, const float* strength, const float* orientation) {
  const auto embedding = grid(height, width);
  const auto shared_graph = grid_graph(height, width);  // kept alive while another shape replaces it
  const FlatGraph& graph = *shared_graph;
  // higra.weight_graph(graph, map, mean / source) as higra's Python binding computes them (float64).
  const auto weights = weight_edges(graph, [strength](hg::index_t s, hg::index_t t) {
    return (static_cast<double>(strength[s]) + static_cast<double>(strength[t])) / 2.0;
  });
  const auto orientations = weight_edges(graph, [orientation](hg::index_t s, hg::index_t) {
    return static_cast<double>(orientation[s]);
  });
  return mean_pb(graph, embedding, weights, orientations);
}

} // namespace scenecut
