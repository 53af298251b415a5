"""Network metrics of one region's force-chain graph (paper eqs. 9-12) and their companions.

Conventions (fixed; ``docs/monitor.md`` says why):

* **nodes** are all grains of the region, including those with no edge (degree 0), so N is
  the same from frame to frame under initial membership and eq. 9 is ``<k> = 2E / N``;
* **clustering** is eq. 11 with ``C_i = 0`` for degree < 2 (igraph
  ``transitivity_avglocal_undirected(mode="zero")``, networkx ``average_clustering``);
* **avg_shortest_path** is eq. 12 over the *connected* pairs only -- the mean hop distance of
  all pairs that a path joins, pooled over the components (igraph
  ``average_path_length(unconn=True)``, Pajek's "average distance among reachable pairs",
  which the paper used); NaN when no pair is connected. It can therefore drop when the
  network splits into pieces, so beside it are published:
* **components** (isolated grains count as components), **largest_component_share** (its
  node count / N), **largest_component_avg_shortest_path** (that component's own eq. 12;
  NaN below two nodes; of equal-sized largest components, the one holding the lowest node
  index) and **efficiency**, the global efficiency
  ``2 / (N (N - 1)) * sum_{i<j} 1 / d_ij`` with ``1/d = 0`` for disconnected pairs (Latora &
  Marchiori; networkx ``global_efficiency``), which falls both when paths lengthen and when
  the network splits.

All path-based numbers come from one distance histogram per component (integer counts of
the pairs at each hop distance), computed exactly by a bit-parallel breadth-first search from
64 grains to a machine word (:func:`monitor.kernels.distance_histograms`, numba; count for
count igraph's ``path_length_hist``, tested): about N E / 64 word operations per diameter
step: all five regions of a 1637-grain pile in 3.7 ms a frame against 15.9 ms with igraph's
one search per node (``benchmarks/bench_monitor.py``, docs/monitor.md). Components and
clustering still come from igraph. Above
:data:`EXACT_MAX_NODES` grains :func:`region_metrics` estimates the shortest-path numbers
from a few seeded breadth-first searches instead (:mod:`monitor.sampled`, with stated
errors); every region of the paper's pile is below it, so the paper's validation is computed
exactly.

Examples
--------
>>> import igraph as ig
>>> m = graph_metrics(ig.Graph(n=4, edges=[(0, 1), (1, 2)]))   # a path plus a lone grain
>>> m.avg_degree, m.avg_shortest_path, m.components
(1.0, 1.3333333333333333, 2)
>>> round(m.efficiency, 6)
0.416667
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import igraph as ig
import numpy as np

# the C-level call, without the Python wrapper's result object (VertexClustering)
_components = ig.GraphBase.connected_components


@dataclass(frozen=True)
class NetworkMetrics:
    """Metrics of one graph; see the module docstring for each convention."""

    nodes: int
    edges: int
    avg_degree: float
    clustering: float
    avg_shortest_path: float
    components: int
    largest_component_share: float
    largest_component_avg_shortest_path: float
    efficiency: float

    def to_dict(self) -> dict[str, float | int]:
        # the fields as they are: dataclasses.asdict deep-copies each number, which was a sixth
        # of a live frame's work up to the alarm line (65 us of 0.4 ms on the paper run's frames)
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


#: Regions of more grains than this get sampled shortest paths (:mod:`monitor.sampled`): above
#: the paper's whole pile (1637 grains) with room for a polydisperse pile of the paper's size;
#: exact here costs ~150 ms a frame, sampled ~3 ms.
EXACT_MAX_NODES = 2500

#: Metric names a detector can watch.
METRIC_NAMES = ("avg_degree", "clustering", "avg_shortest_path", "components",
                "largest_component_share", "largest_component_avg_shortest_path", "efficiency")


def _histograms(n: int, edges: np.ndarray, membership: np.ndarray, sizes: np.ndarray,
                giant: int) -> tuple[np.ndarray, np.ndarray]:
    """``(pooled, giant)``: ``h[d]`` = unordered pairs at hop distance d (``h[0] = 0``), int64,
    over all components and in the largest one, as long as the longest distance + 1 (igraph's
    ``path_length_hist`` length: the efficiency's float sum then adds the same terms).

    The nodes are renumbered component by component so that each is a range of the exact
    bit-parallel search (:func:`monitor.kernels.distance_histograms`, 5-10x igraph's).
    """
    from . import kernels

    order = np.argsort(membership, kind="stable")
    pos = np.empty(n, dtype=np.int64)
    pos[order] = np.arange(n)
    starts = np.zeros(len(sizes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=starts[1:])
    e = pos[np.asarray(edges, dtype=np.int64).reshape(-1, 2)]
    indptr, indices, _ = kernels.csr(n, np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1]))
    pooled, giant_hist = kernels.distance_histograms(indptr, indices, starts, giant)
    return _trimmed(pooled), _trimmed(giant_hist)


def _trimmed(h: np.ndarray) -> np.ndarray:
    nonzero = np.flatnonzero(h)
    return h[:nonzero[-1] + 1] if len(nonzero) else np.zeros(1, dtype=np.int64)


def _mean_distance(h: np.ndarray) -> float:
    pairs = int(h.sum())
    if pairs == 0:
        return math.nan
    # integer sums, one division: the same value whatever the order of components
    return int(np.dot(np.arange(len(h), dtype=np.int64), h)) / pairs


def graph_metrics(graph: ig.Graph, edges: np.ndarray | None = None) -> NetworkMetrics:
    """All metrics of an undirected, simple igraph graph.

    Parameters
    ----------
    graph : igraph.Graph
        Nodes are the region's grains (isolated ones included), edges their links.
    edges : (E, 2) int array, optional
        The graph's edge list, when at hand (saves reading it back from igraph).
    """
    n = graph.vcount()
    e = graph.ecount()
    if n == 0:
        return NetworkMetrics(0, 0, math.nan, math.nan, math.nan, 0, math.nan, math.nan, math.nan)
    membership = np.asarray(_components(graph), dtype=np.int64)
    sizes = np.bincount(membership)
    giant = int(np.argmax(sizes))
    if edges is None:
        edges = np.array(graph.get_edgelist(), dtype=np.int64).reshape(-1, 2)
    pooled, giant_hist = _histograms(n, edges, membership, sizes, giant)
    d = np.arange(1, len(pooled), dtype=np.float64)
    efficiency = float(np.sum(pooled[1:] / d)) / (n * (n - 1) / 2) if n > 1 else 0.0
    return NetworkMetrics(
        nodes=n,
        edges=e,
        avg_degree=2.0 * e / n,
        clustering=float(graph.transitivity_avglocal_undirected(mode="zero")),
        avg_shortest_path=_mean_distance(pooled),
        components=len(sizes),
        largest_component_share=int(sizes[giant]) / n,
        largest_component_avg_shortest_path=_mean_distance(giant_hist),
        efficiency=efficiency,
    )


def region_metrics(n: int, edges: np.ndarray, coordinates: np.ndarray | None = None, *,
                   exact_max_nodes: int = EXACT_MAX_NODES, sources: int | None = None,
                   seed: int = 0) -> tuple[NetworkMetrics, "SampledMetrics | None"]:
    """A region's metrics, exact up to ``exact_max_nodes`` grains, else sampled.

    Parameters
    ----------
    n : int
        Grains of the region (nodes 0 .. n-1).
    edges : (E, 2) int array
        Links between them.
    coordinates : (n, 2) float array, optional, m
        Grain positions: the sampled estimator's strata and fit use them.
    exact_max_nodes, sources, seed
        The size above which to sample, the searches to sample with (default
        :data:`monitor.sampled.DEFAULT_SOURCES`) and their seed.

    Returns
    -------
    (NetworkMetrics, SampledMetrics or None)
        The metrics, and the sampled estimate with its stated errors (None when exact).
    """
    if n <= exact_max_nodes:
        e = np.asarray(edges).reshape(-1, 2)
        return graph_metrics(ig.Graph(n=n, edges=e.tolist()), e), None
    from . import sampled  # numba: only for big regions

    est = sampled.sampled_metrics(n, edges, sources if sources is not None else sampled.DEFAULT_SOURCES,
                                  seed, coordinates)
    return est.metrics, est


def networkx_metrics(n: int, edges) -> NetworkMetrics:
    """The same metrics recomputed independently with networkx (tests and benchmarks).

    Parameters
    ----------
    n : int
        Number of nodes (0 .. n-1).
    edges : iterable of (int, int)
    """
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from((int(a), int(b)) for a, b in edges)
    if n == 0:
        return NetworkMetrics(0, 0, math.nan, math.nan, math.nan, 0, math.nan, math.nan, math.nan)
    # largest first; ties go to the component holding the lowest node, as igraph numbers them
    comps = sorted(nx.connected_components(g), key=lambda c: (-len(c), min(c)))
    total = pairs = 0.0
    for c in comps:
        if len(c) > 1:
            p = len(c) * (len(c) - 1) / 2
            total += nx.average_shortest_path_length(g.subgraph(c)) * p
            pairs += p
    big = comps[0]
    return NetworkMetrics(
        nodes=n,
        edges=g.number_of_edges(),
        avg_degree=sum(d for _, d in g.degree()) / n,
        clustering=nx.average_clustering(g),
        avg_shortest_path=total / pairs if pairs else math.nan,
        components=len(comps),
        largest_component_share=len(big) / n,
        largest_component_avg_shortest_path=(
            nx.average_shortest_path_length(g.subgraph(big)) if len(big) > 1 else math.nan),
        efficiency=nx.global_efficiency(g),
    )
