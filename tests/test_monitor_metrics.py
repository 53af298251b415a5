"""igraph metrics equal an independent networkx recomputation (the documented conventions)."""

import math

import igraph as ig
import numpy as np
import pytest

from monitor.metrics import NetworkMetrics, graph_metrics, networkx_metrics
from monitor.network import make_edge_rule
from monitor.regions import default_regions
from monitor.synthetic import hex_pile_frame
from sim.scenario import load_scenario


def assert_same(a, b):
    # networkx sums ~1e5 float terms one by one, igraph-side sums are exact integer counts, so
    # the float sums (efficiency) agree to round-off only
    for name, va in a.to_dict().items():
        vb = getattr(b, name)
        if isinstance(va, float) and math.isnan(va):
            assert math.isnan(vb), name
        else:
            assert va == pytest.approx(vb, rel=1e-10, abs=1e-15), name


def random_edges(rng, n, p):
    iu, ju = np.triu_indices(n, 1)
    keep = rng.random(len(iu)) < p
    return list(zip(iu[keep].tolist(), ju[keep].tolist()))


@pytest.mark.parametrize("seed", range(12))
def test_random_graphs_equal_networkx(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 60))
    p = float(rng.choice([0.01, 0.03, 0.08, 0.3]))   # from dust to well connected
    edges = random_edges(rng, n, p)
    assert_same(graph_metrics(ig.Graph(n=n, edges=edges)), networkx_metrics(n, edges))


@pytest.mark.parametrize("n, edges, expected", [
    (1, [], dict(avg_degree=0.0, clustering=0.0, components=1, efficiency=0.0)),
    (2, [(0, 1)], dict(avg_degree=1.0, avg_shortest_path=1.0, efficiency=1.0)),
    (3, [(0, 1), (1, 2), (0, 2)], dict(clustering=1.0, avg_shortest_path=1.0)),
    # two separate edges: pooled L = 1 over the 2 connected pairs; E = 2 / 6
    (4, [(0, 1), (2, 3)], dict(avg_shortest_path=1.0, components=2, efficiency=1 / 3,
                               largest_component_share=0.5)),
])
def test_hand_made_graphs(n, edges, expected):
    m = graph_metrics(ig.Graph(n=n, edges=edges))
    for k, v in expected.items():
        assert getattr(m, k) == pytest.approx(v)
    assert_same(m, networkx_metrics(n, edges))


def test_no_edges_gives_nan_path_length():
    m = graph_metrics(ig.Graph(n=5))
    assert math.isnan(m.avg_shortest_path) and math.isnan(m.largest_component_avg_shortest_path)
    assert m.components == 5 and m.efficiency == 0.0
    assert math.isnan(graph_metrics(ig.Graph(n=0)).avg_degree)


def test_pooled_and_largest_component_path_lengths_differ_after_a_split():
    # a 6-path split into a 4-path and a 2-path: pooled L mixes both, the largest keeps its own
    edges = [(0, 1), (1, 2), (2, 3), (4, 5)]
    m = graph_metrics(ig.Graph(n=6, edges=edges))
    assert m.largest_component_avg_shortest_path == pytest.approx(10 / 6)
    assert m.avg_shortest_path == pytest.approx((10 + 1) / 7)
    assert m.largest_component_share == pytest.approx(4 / 6)


def test_matches_igraph_own_average_path_length_and_clustering():
    rng = np.random.default_rng(5)
    edges = random_edges(rng, 200, 0.012)
    g = ig.Graph(n=200, edges=edges)
    m = graph_metrics(g)
    assert m.avg_shortest_path == pytest.approx(g.average_path_length(directed=False, unconn=True), rel=1e-12)
    assert m.clustering == pytest.approx(g.transitivity_avglocal_undirected(mode="zero"), rel=1e-12)


@pytest.mark.parametrize("rule", ["all", "strong", "bonds"])
def test_region_graphs_of_a_pile_frame_equal_networkx(rule):
    s = load_scenario("paper")
    f = hex_pile_frame(s, n_particles=400, contacts=850, seed=3)
    edges = make_edge_rule(rule).edges(f.contacts)
    masks = default_regions(s).masks(f.particles.x, f.particles.y)
    for mask in masks:
        members = np.flatnonzero(mask)
        if len(members) == 0:
            continue
        local = np.full(len(mask), -1)
        local[members] = np.arange(len(members))
        sel = mask[edges[:, 0]] & mask[edges[:, 1]]
        e = np.column_stack((local[edges[sel, 0]], local[edges[sel, 1]])).tolist()
        assert_same(graph_metrics(ig.Graph(n=len(members), edges=e)), networkx_metrics(len(members), e))


def _igraph_histogram(g):
    """igraph's own path-length histogram (unordered pairs at distance 1, 2, ...)."""
    return [int(c) for _, _, c in g.path_length_hist(directed=False).bins()]


@pytest.mark.parametrize("seed", range(6))
def test_bit_parallel_histograms_equal_igraphs_count_for_count(seed):
    """The exact distance histograms (monitor.kernels, 64 sources a word, several words and
    batches) are igraph's path_length_hist, pooled and per largest component; components of
    1, 2 and more nodes, sizes around the word and batch boundaries (64, 512)."""
    from monitor import metrics as M

    rng = np.random.default_rng(seed)
    n = int(rng.choice([5, 63, 64, 65, 300, 700]))
    e = rng.integers(0, n, size=(int(rng.integers(n // 2, 2 * n)), 2))
    g = ig.Graph(n=n, edges=e[e[:, 0] != e[:, 1]].tolist()).simplify()
    edges = np.array(g.get_edgelist(), dtype=np.int64).reshape(-1, 2)
    membership = np.array(g.connected_components().membership)
    sizes = np.bincount(membership)
    giant = int(np.argmax(sizes))
    pooled, giant_hist = M._histograms(n, edges, membership, sizes, giant)
    assert pooled[1:].tolist() == _igraph_histogram(g) or (pooled.tolist() == [0] and g.ecount() == 0)
    sub = g.induced_subgraph(np.flatnonzero(membership == giant).tolist())
    want = _igraph_histogram(sub)
    assert giant_hist[1:].tolist() == want or (giant_hist.tolist() == [0] and not want)


def test_a_whole_paper_pile_over_several_batches_equals_igraph():
    """1637 grains in one component: four batches of 512 sources."""
    from monitor import metrics as M

    f = hex_pile_frame(load_scenario("paper"), seed=3)
    e = np.column_stack((f.contacts.i, f.contacts.j)).astype(np.int64)
    g = ig.Graph(n=len(f.particles), edges=e.tolist()).simplify()
    membership = np.array(g.connected_components().membership)
    sizes = np.bincount(membership)
    pooled, _ = M._histograms(g.vcount(), np.array(g.get_edgelist()), membership, sizes, int(np.argmax(sizes)))
    assert pooled[1:].tolist() == _igraph_histogram(g)


def test_metrics_to_dict_is_every_field_in_order_as_asdict_gives_it():
    from dataclasses import asdict

    m = NetworkMetrics(nodes=5, edges=4, avg_degree=1.6, clustering=0.0, avg_shortest_path=2.0,
                       components=1, largest_component_share=1.0,
                       largest_component_avg_shortest_path=2.0, efficiency=float("nan"))
    d = m.to_dict()
    assert list(d) == list(asdict(m)) == list(NetworkMetrics.__dataclass_fields__)
    assert {k: v for k, v in d.items() if k != "efficiency"} == {k: v for k, v in asdict(m).items()
                                                                 if k != "efficiency"}
    assert math.isnan(d["efficiency"])
