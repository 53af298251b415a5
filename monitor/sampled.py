"""Shortest-path metrics of big regions from breadth-first searches out of a few seeded sources.

The exact metrics (:func:`monitor.metrics.graph_metrics`) search from every node: about N E
work, 63 ms for the paper's 1637 grains, minutes for 10^5. Here the same
:class:`~monitor.metrics.NetworkMetrics` come from

* **exact** parts, in O(N + E): nodes, edges, degree, components, largest-component share and
  clustering (a triangle count over sorted neighbour lists);
* **estimated** parts, from k breadth-first searches: ``avg_shortest_path`` (eq. 12 over the
  connected pairs), ``largest_component_avg_shortest_path`` and ``efficiency``.

How the sources are drawn. Components of at most :data:`EXACT_COMPONENT` nodes are searched
from every node (exact; they cost at most that many times their size). In each bigger
component the nodes are put in order along the component (by hop distance from a peripheral
node: a node farthest from a seeded random node), cut into equal strata, and two sources are
drawn at random in each stratum (numpy ``default_rng(seed)``): a node's mean distance to the
rest varies mostly with where it lies, so strata along the component take most of that
variation out of the estimate. The sources of the big components are shared out by component
size, at least one stratum each.

Estimators and their error. For a source s of component c, ``a_s`` is its mean hop distance to
the other ``n_c - 1`` nodes and ``h_s`` its sum of ``1/d``. The component's ordered-pair sums
are estimated by the stratified means (``n_c (n_c - 1) sum_h W_h mean(a)_h`` and
``n_c sum_h W_h mean(h)_h``, W_h the stratum's share of nodes), which are unbiased. Their
variance is estimated from the two draws per stratum (with the finite-population correction),
and the stated error of each estimated metric is **two standard errors** (about a 95 % interval
for a sum over many strata) -- ``SampledMetrics.errors`` gives them relative to the value.
Components and the largest-component share are exact, so their error is 0. The error shrinks
as ``1 / sqrt(k)``; ``benchmarks/bench_monitor.py --scale`` measures it against the exact values
and the coverage of the stated error.

Examples
--------
A path of 100 nodes: a node's mean distance is quadratic in its place along the path, so the
fit is exact and so is the estimate (exact: 101 / 3); efficiency is estimated within its error.

>>> import numpy as np
>>> edges = np.array([(i, i + 1) for i in range(99)])
>>> r = sampled_metrics(100, edges, sources=20, seed=0)
>>> round(r.metrics.avg_shortest_path, 9), r.metrics.components, r.sources
(33.666666667, 1, 23)
>>> abs(r.metrics.efficiency / 0.0845934852 - 1) < r.errors["efficiency"]
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .kernels import PAD_WIDTH, bfs_sums, components, csr, hop_distances, mean_clustering, padded_adjacency
from .metrics import NetworkMetrics

#: components up to this size are searched from every node
EXACT_COMPONENT = 64
#: default number of sampled sources (breadth-first searches) per region
DEFAULT_SOURCES = 16



@dataclass(frozen=True)
class SampledMetrics:
    """Metrics with the sampled ones' stated errors.

    ``errors`` maps each estimated metric to two standard errors relative to its value (0 for
    an exact one); ``sources`` is how many breadth-first searches were made in all.
    """

    metrics: NetworkMetrics
    errors: dict[str, float]
    sources: int
    seed: int


# --- the estimator ----------------------------------------------------------------------------


def _reset(dist: np.ndarray) -> None:
    dist[:] = -1


def _hops_from(indptr, indices, node, members, dist, queue) -> np.ndarray:
    hop_distances(indptr, indices, node, dist, queue)
    d = dist[members].astype(np.float64)
    _reset(dist)
    return d


def hop_coordinates(indptr, indices, members, rng, dist, queue) -> np.ndarray:
    """(n_c, 2) stand-in coordinates of a component's nodes when no positions are given: hop
    distances from two peripheral nodes (r1 farthest from a random node, r2 farthest from r1),
    turned into ``(d1 - d2, d1 + d2)`` (along and across the component). Three searches."""
    d0 = _hops_from(indptr, indices, members[rng.integers(len(members))], members, dist, queue)
    d1 = _hops_from(indptr, indices, members[int(np.argmax(d0))], members, dist, queue)
    d2 = _hops_from(indptr, indices, members[int(np.argmax(d1))], members, dist, queue)
    return np.column_stack((d1 - d2, d1 + d2))


def grid_strata(coords: np.ndarray, strata: int) -> list[np.ndarray]:
    """``strata`` groups of row indices of ``coords`` (n, 2) tiling them like a grid: columns
    of equal count along the first coordinate, each cut into cells along the second."""
    n = len(coords)
    cols = max(1, int(round(math.sqrt(strata))))
    order = np.argsort(coords[:, 0], kind="stable")
    col_bounds = np.linspace(0, n, cols + 1).round().astype(np.int64)
    groups = []
    for k in range(cols):
        col = order[col_bounds[k]:col_bounds[k + 1]]
        rows = max(1, min(strata // cols + (1 if k < strata % cols else 0), len(col)))
        col = col[np.argsort(coords[col, 1], kind="stable")]
        bounds = np.linspace(0, len(col), rows + 1).round().astype(np.int64)
        groups.extend(col[bounds[h]:bounds[h + 1]] for h in range(rows) if bounds[h + 1] > bounds[h])
    return groups


def _terms(z: np.ndarray, degree: np.ndarray, k: int):
    """The fit's terms, one array each: a polynomial in the (normalised) coordinates -- cubic
    when the k sources can carry it (k >= 24), else quadratic (k >= 10), linear (k >= 6) or the
    mean alone -- plus the node's degree from k >= 6 (a source's sum of 1/d is mostly its first
    shells). The quadratic terms matter: a node's mean distance is about quadratic in its
    position (linear, the error at 4x the paper's grains was 5-7 %; quadratic, 0.3-0.4 %)."""
    u, v = z[:, 0], z[:, 1]
    yield np.ones_like(u)
    if k >= 6:
        yield from (u, v, degree)
    if k >= 10:
        yield from (u * u, u * v, v * v)
    if k >= 24:
        yield from (u ** 3, u * u * v, u * v * v, v ** 3)


def _design(z: np.ndarray, degree: np.ndarray, k: int) -> np.ndarray:
    return np.column_stack(list(_terms(z, degree, k)))


def _independent_columns(x: np.ndarray, tol: float = 1e-9) -> list[int]:
    """Columns of ``x`` that are not (nearly) combinations of the ones before them.

    A column constant or collinear on the sources (say every source has degree 4) would be
    fitted with an arbitrary coefficient and extrapolated to the nodes where it varies: drop it.
    """
    keep: list[int] = []
    basis: list[np.ndarray] = []
    for c in range(x.shape[1]):
        r = x[:, c].astype(np.float64).copy()
        norm = np.linalg.norm(r)
        for q in basis:
            r -= np.dot(q, r) * q
        if norm > 0 and np.linalg.norm(r) > tol * norm:
            keep.append(c)
            basis.append(r / np.linalg.norm(r))
    return keep


def model_assisted_means(z_all: np.ndarray, degree: np.ndarray, picked: np.ndarray, ys,
                         weights: np.ndarray) -> list[tuple[float, float]]:
    """Means over all nodes of quantities known at the sources ``picked`` (row indices into
    ``z_all``): ``(estimate, variance)`` for each array in ``ys``.

    Difference (model-assisted) estimator: a least-squares fit in the coordinates and degree,
    averaged over every node, plus the stratum-weighted mean of the residuals at the sources
    (``weights``, summing to 1) -- unbiased for a stratified draw whatever the fit, and as
    precise as the fit is good (a node's mean distance is mostly a smooth function of where it
    lies). Variance from the residuals, ``(1 - k/n) sum e^2 / (k (k - p))``.
    """
    n, k = len(z_all), len(picked)
    # column by column: numpy's axis-0 reduction of an (n, 2) array was 25x slower (8 ms at 10^5)
    lo = np.array([z_all[:, c].min() for c in range(z_all.shape[1])])
    hi = np.array([z_all[:, c].max() for c in range(z_all.shape[1])])
    z = (z_all - 0.5 * (lo + hi)) / np.where(hi > lo, hi - lo, 1.0)
    deg = degree.astype(np.float64)
    x_s = _design(z[picked], deg[picked], k)
    keep = _independent_columns(x_s)
    x_s = x_s[:, keep]
    x_bar = np.array([t.mean() for t in _terms(z, deg, k)])[keep]  # the fit's mean: x_bar . coef
    p = x_s.shape[1]
    out = []
    for y in ys:
        coef, *_ = np.linalg.lstsq(x_s, y, rcond=None)
        resid = y - x_s @ coef
        est = float(x_bar @ coef + np.dot(weights, resid))
        out.append((est, (1.0 - k / n) * float(np.sum(resid ** 2)) / (k * max(k - p, 1))))
    return out


def sampled_metrics(n: int, edges: np.ndarray, sources: int = DEFAULT_SOURCES, seed: int = 0,
                    coordinates: np.ndarray | None = None, threads: int = 1) -> SampledMetrics:
    """The region's :class:`NetworkMetrics`, shortest paths estimated from ``sources`` searches.

    Parameters
    ----------
    n : int
        Nodes 0 .. n-1 (the region's grains, isolated ones included).
    edges : (E, 2) int array
        Undirected links (repeats and self-loops are ignored).
    sources : int
        Breadth-first searches to share out over the components bigger than
        :data:`EXACT_COMPONENT` (at least 2 per such component, rounded to pairs).
    seed : int
        Seed of ``numpy.random.default_rng``: the same graph and seed give the same numbers.
    coordinates : (n, 2) float array, optional
        Where the nodes are (the grains' x, y, m): strata and the fit use them. Without them,
        hop distances from two peripheral nodes stand in (three more searches per component).
    threads : int
        Threads for the searches (the results do not depend on it). One by default: the
        monitor usually shares the machine with the simulator, and on a loaded 2-core machine
        two threads were slower (10^5 grains: 129 ms a frame against 76 ms at load 5.5).
    """
    if sources < 2:
        raise ValueError(f"sources must be >= 2, got {sources}")
    threads = min(int(threads), numba.config.NUMBA_NUM_THREADS)
    if n == 0:
        nan = math.nan
        return SampledMetrics(NetworkMetrics(0, 0, nan, nan, nan, 0, nan, nan, nan), {}, 0, seed)
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    indptr, indices, m = csr(n, np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1]))
    label, sizes = components(indptr, indices)
    degree = np.diff(indptr)
    giant = int(np.argmax(sizes))
    rng = np.random.default_rng(seed)
    dist = np.full(n, -1, np.int32)
    queue = np.empty(n + 1, np.int32)  # hop_distances writes one past the last node
    big = np.flatnonzero(sizes > EXACT_COMPONENT)
    small_nodes = np.flatnonzero(sizes[label] <= EXACT_COMPONENT)
    # exact part: every node of the small components
    adj = padded_adjacency(indptr, indices, min(PAD_WIDTH, max(1, int(degree.max()))))
    sd, si = bfs_sums(indptr, indices, small_nodes, threads, adj)
    dist_sum = [float(sd.sum())]  # ordered pairs
    dist_var = [0.0]
    inv_sum = [float(si.sum())]
    inv_var = [0.0]
    pairs = float(np.sum(sizes * (sizes - 1.0)))
    giant_mean, giant_rel = math.nan, 0.0
    if 1 < sizes[giant] <= EXACT_COMPONENT:
        giant_mean = float(sd[label[small_nodes] == giant].sum()) / (sizes[giant] * (sizes[giant] - 1.0))
    used = len(small_nodes)
    share = sizes[big] / sizes[big].sum() if len(big) else np.zeros(0)
    for c, w in zip(big.tolist(), share):
        nc = int(sizes[c])
        members = np.flatnonzero(label == c)
        if coordinates is not None:
            z = np.asarray(coordinates, dtype=np.float64)[members]
        else:
            z = hop_coordinates(indptr, indices, members, rng, dist, queue)
            used += 3
        groups = grid_strata(z, max(2, min(nc, int(round(sources * w)))))
        picked = np.array([g[rng.integers(len(g))] for g in groups])
        weights = np.array([len(g) for g in groups], dtype=np.float64) / nc
        sd, si = bfs_sums(indptr, indices, members[picked], threads, adj)
        used += len(picked)
        (mean_a, var_a), (mean_h, var_h) = model_assisted_means(
            z, degree[members], picked, (sd / (nc - 1.0), si), weights)
        p_c = nc * (nc - 1.0)
        dist_sum.append(p_c * mean_a)
        dist_var.append(p_c**2 * var_a)
        inv_sum.append(nc * mean_h)
        inv_var.append(nc**2 * var_h)
        if c == giant:
            giant_mean, giant_rel = mean_a, 2.0 * math.sqrt(var_a) / mean_a
    total_d, total_inv = sum(dist_sum), sum(inv_sum)
    avg = total_d / pairs if pairs else math.nan
    eff = total_inv / (n * (n - 1.0)) if n > 1 else 0.0
    rel = lambda s, v: 2.0 * math.sqrt(sum(v)) / s if s > 0 else 0.0
    metrics = NetworkMetrics(
        nodes=n, edges=int(m), avg_degree=2.0 * m / n, clustering=float(mean_clustering(indptr, indices)),
        avg_shortest_path=avg, components=len(sizes), largest_component_share=int(sizes[giant]) / n,
        largest_component_avg_shortest_path=giant_mean if sizes[giant] > 1 else math.nan,
        efficiency=eff)
    errors = {"avg_shortest_path": rel(total_d, dist_var), "efficiency": rel(total_inv, inv_var),
              "largest_component_avg_shortest_path": giant_rel, "components": 0.0,
              "largest_component_share": 0.0, "clustering": 0.0, "avg_degree": 0.0}
    return SampledMetrics(metrics, errors, used, seed)
