"""The sampled shortest-path estimator against igraph's exact metrics and networkx."""

from __future__ import annotations

import math
import warnings

import igraph as ig
import networkx as nx
import numpy as np
import pytest

from monitor import sampled as S
from monitor.metrics import graph_metrics, region_metrics
from monitor.synthetic import crack_run, scaled_pile_frame
from sim.scenario import load_scenario


def random_graph(n, m, seed):
    rng = np.random.default_rng(seed)
    e = rng.integers(0, n, size=(m, 2))
    return e


def as_csr(n, e):
    e = np.asarray(e, dtype=np.int64)
    return S.csr(n, np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1]))


@pytest.mark.parametrize("seed", range(4))
def test_kernels_match_igraph_on_random_graphs_with_repeats_and_loops(seed):
    n = 300
    e = random_graph(n, 420, seed)  # sparse: several components, repeats and self-loops
    g = ig.Graph(n=n, edges=e.tolist()).simplify()
    ptr, idx, m = as_csr(n, e)
    assert m == g.ecount()
    for u in (0, 7, 150, 299):
        assert idx[ptr[u]:ptr[u + 1]].tolist() == sorted(g.neighbors(u))
    label, sizes = S.components(ptr, idx)
    assert label.tolist() == g.connected_components().membership
    assert S.mean_clustering(ptr, idx) == pytest.approx(g.transitivity_avglocal_undirected(mode="zero"), rel=1e-12)
    # every node a source: the sums are exactly the all-pairs ones
    sd, si = S.bfs_sums(ptr, idx, np.arange(n, dtype=np.int64))
    exact = graph_metrics(g)
    assert sd.sum() / np.sum(sizes * (sizes - 1.0)) == pytest.approx(exact.avg_shortest_path, rel=1e-12)
    assert si.sum() / (n * (n - 1.0)) == pytest.approx(nx.global_efficiency(g.to_networkx()), rel=1e-12)


def test_small_components_are_exact():
    # 40 paths of 30 nodes: all below EXACT_COMPONENT, searched from every node
    e = np.array([(30 * c + i, 30 * c + i + 1) for c in range(40) for i in range(29)])
    r = S.sampled_metrics(1200, e, sources=8, seed=3)
    exact = graph_metrics(ig.Graph(n=1200, edges=e.tolist()))
    assert r.metrics.avg_shortest_path == pytest.approx(exact.avg_shortest_path, rel=1e-12)
    assert r.metrics.efficiency == pytest.approx(exact.efficiency, rel=1e-12)
    assert r.metrics.components == 40 and r.errors["avg_shortest_path"] == 0.0


@pytest.fixture(scope="module")
def big_frame():
    """A synthetic pile of 4x the paper's grains (6548) and its exact metrics."""
    f = scaled_pile_frame(load_scenario("paper"), 4, seed=1)
    e = np.column_stack((f.contacts.i, f.contacts.j)).astype(np.int64)
    xy = np.column_stack((f.particles.x, f.particles.y))
    return len(f.particles), e, xy, graph_metrics(ig.Graph(n=len(f.particles), edges=e.tolist()))


def test_estimate_is_within_its_stated_error_and_exact_parts_are_exact(big_frame):
    n, e, xy, exact = big_frame
    r = S.sampled_metrics(n, e, sources=16, seed=0, coordinates=xy)
    m = r.metrics
    assert (m.nodes, m.edges, m.components) == (exact.nodes, exact.edges, exact.components)
    assert m.largest_component_share == exact.largest_component_share
    assert m.clustering == pytest.approx(exact.clustering, rel=1e-12)
    for name in ("avg_shortest_path", "efficiency", "largest_component_avg_shortest_path"):
        err = abs(getattr(m, name) / getattr(exact, name) - 1)
        assert 0 < r.errors[name] < 0.03, name
        assert err <= r.errors[name], (name, err, r.errors[name])
    assert abs(m.avg_shortest_path / exact.avg_shortest_path - 1) < 0.01


def test_same_seed_same_numbers_other_seed_other_sources(big_frame):
    n, e, xy, _ = big_frame
    a, b = (S.sampled_metrics(n, e, 16, 5, xy) for _ in range(2))
    assert a == b
    assert S.sampled_metrics(n, e, 16, 6, xy).metrics.avg_shortest_path != a.metrics.avg_shortest_path


def test_without_positions_hop_coordinates_stand_in(big_frame):
    n, e, _, exact = big_frame
    r = S.sampled_metrics(n, e, sources=16, seed=0)
    assert r.sources > 16  # three searches more per big component for the coordinates
    assert abs(r.metrics.avg_shortest_path / exact.avg_shortest_path - 1) < max(r.errors["avg_shortest_path"], 0.03)


def test_region_metrics_is_exact_up_to_the_limit_and_sampled_above(big_frame):
    n, e, xy, exact = big_frame
    m, est = region_metrics(n, e, xy, exact_max_nodes=n)
    assert est is None and m == exact
    m, est = region_metrics(n, e, xy, exact_max_nodes=n - 1)
    assert est is not None and m == est.metrics and m.components == exact.components


def test_monitor_announces_sampling_once_per_region():
    from monitor.online import Monitor, SampledPathsWarning

    s = load_scenario("paper")
    exact = Monitor(s)
    sampled = Monitor(s, exact_max_nodes=300)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        for record in crack_run(s, frames=3, crack_frame=2):
            exact.process(record)
            sampled.process(record)
    notes = [w for w in seen if issubclass(w.category, SampledPathsWarning)]
    big = [r for r in sampled._regions if r.members is not None and len(r.members) > 300]
    assert big and len(notes) == len(big)
    assert all("seeded breadth-first searches" in str(w.message) for w in notes)
    for a, b in zip(exact._regions, sampled._regions):
        if len(a.members) <= 300:
            assert a.metrics == b.metrics
        else:
            assert a.metrics.components == b.metrics.components
            assert b.metrics.avg_shortest_path == pytest.approx(a.metrics.avg_shortest_path, rel=0.05)


def test_bad_source_count_is_refused():
    with pytest.raises(ValueError, match="sources"):
        S.sampled_metrics(10, np.zeros((0, 2), np.int64), sources=1)
    r = S.sampled_metrics(0, np.zeros((0, 2), np.int64))
    assert r.metrics.nodes == 0 and math.isnan(r.metrics.avg_shortest_path)


def test_search_sums_of_a_hub_beyond_the_padded_slots_equal_igraph():
    """A star of 19 leaves and a path: the hub's neighbours overflow the padded table
    (monitor.kernels.PAD_WIDTH slots) and are read from the CSR; every node a source."""
    n = 40
    e = np.array([(0, i) for i in range(1, 20)] + [(i, i + 1) for i in range(19, 39)])
    ptr, idx, _ = as_csr(n, e)
    assert np.diff(ptr).max() > S.PAD_WIDTH
    sd, si = S.bfs_sums(ptr, idx, np.arange(n, dtype=np.int64))
    d = np.array(ig.Graph(n=n, edges=e.tolist()).distances(), dtype=np.float64)
    assert sd.tolist() == d.sum(axis=1).astype(np.int64).tolist()
    inv = np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 0.0).sum(axis=1)
    assert si == pytest.approx(inv, rel=1e-12)
