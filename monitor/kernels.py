"""numba kernels of the monitor's graphs (pure functions on neighbour lists; no I/O).

* :func:`csr` -- sorted, de-duplicated neighbour lists of an edge list;
* :func:`hop_distances`, :func:`components` -- breadth-first search, component labels;
* :func:`mean_clustering` -- the mean local clustering (igraph ``mode="zero"``);
* :func:`bfs_sums` -- per source, the sums of hop distances and of their inverses (the sampled
  estimator, :mod:`monitor.sampled`);
* :func:`distance_histograms` -- the exact distance histogram of every component, with a
  bit-parallel breadth-first search from up to 512 sources at once (the exact metrics,
  :func:`monitor.metrics.graph_metrics`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sim.kernels import layer
from sim.kernels.sort import insertion_sort

layer.prefer_openmp()  # the simulator's threading-layer choice, before any parallel call
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_jit_parallel = numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)


@_jit
def csr(n, ei, ej):
    """Sorted, de-duplicated neighbour lists ``(indptr, indices)`` of an undirected edge list
    (self-loops dropped) and the number of distinct edges."""
    m = ei.shape[0]
    deg = np.zeros(n + 1, np.int64)
    for e in range(m):
        if ei[e] != ej[e]:
            deg[ei[e] + 1] += 1
            deg[ej[e] + 1] += 1
    ptr = np.cumsum(deg)
    fill = ptr[:-1].copy()
    idx = np.empty(ptr[n], np.int32)
    for e in range(m):
        a, b = ei[e], ej[e]
        if a != b:
            idx[fill[a]] = b
            fill[a] += 1
            idx[fill[b]] = a
            fill[b] += 1
    # sort each list (insertion sort: lists are a few entries long) and drop repeats, compacting
    out_ptr = np.zeros(n + 1, np.int64)
    w = 0
    for u in range(n):
        lo, hi = ptr[u], ptr[u + 1]
        insertion_sort(idx, lo, hi)
        start = w
        for a in range(lo, hi):
            if w == start or idx[a] != idx[w - 1]:
                idx[w] = idx[a]
                w += 1
        out_ptr[u + 1] = w
    return out_ptr, idx[:w].copy(), w // 2


@_jit
def hop_distances(indptr, indices, source, dist, queue):
    """Hop distance of every node from ``source`` into ``dist`` (-1 where not reached; ``dist``
    must come in -1 where not yet reached); returns how many nodes were reached, which are
    ``queue[:reached]``. ``queue`` needs one slot more than the nodes that can be reached.

    Branch-free inner loop: every neighbour is written at the queue's tail and the tail moves
    on only for a new node, so no mispredicted branch per edge (1.5x faster at 10^5 grains)."""
    dist[source] = 0
    queue[0] = source
    head, tail = 0, 1
    while head < tail:
        u = queue[head]
        head += 1
        du = dist[u] + 1
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            d = dist[v]
            new = d < 0  # branch-free: write v at the tail always, move the tail if new
            dist[v] = du if new else d
            queue[tail] = v
            tail += new
    return tail


@_jit
def components(indptr, indices):
    """Component label of every node (numbered in order of their lowest node) and sizes."""
    n = indptr.shape[0] - 1
    label = np.full(n, -1, np.int64)
    dist = np.full(n, -1, np.int64)  # never reset: a reached node is not searched from again
    queue = np.empty(n + 1, np.int32)
    sizes = np.zeros(n, np.int64)
    c = 0
    for s in range(n):
        if dist[s] >= 0:
            continue
        reached = hop_distances(indptr, indices, s, dist, queue)
        for q in range(reached):
            label[queue[q]] = c
        sizes[c] = reached
        c += 1
    return label, sizes[:c].copy()


@_jit
def mean_clustering(indptr, indices):
    """Mean local clustering, ``C_i = 0`` below degree 2 (igraph ``mode="zero"``).

    Each triangle u < v < w is found once, by merging the sorted lists of u's and v's higher
    neighbours along the edge (u, v), and counted at its three corners.
    """
    n = indptr.shape[0] - 1
    tri = np.zeros(n, np.int64)
    for u in range(n):
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            if v <= u:
                continue
            a, b = e + 1, indptr[v]
            a_end, b_end = indptr[u + 1], indptr[v + 1]
            while b < b_end and indices[b] <= v:
                b += 1
            while a < a_end and b < b_end:
                x, y = indices[a], indices[b]
                if x == y:
                    tri[u] += 1
                    tri[v] += 1
                    tri[x] += 1
                    a += 1
                    b += 1
                elif x < y:
                    a += 1
                else:
                    b += 1
    total = 0.0
    for u in range(n):
        d = indptr[u + 1] - indptr[u]
        if d >= 2:
            total += 2.0 * tri[u] / (d * (d - 1.0))
    return total / n if n else math.nan


#: neighbour slots per node in :func:`padded_adjacency` (a grain has at most 6 contacts on a
#: 2-D lattice of equal discs; the rest of a busier node's list is read from the CSR)
PAD_WIDTH = 8


@_jit
def padded_adjacency(indptr, indices, width):
    """``(n + 1, width)`` neighbour table: row u holds u's first ``width`` neighbours, then
    ``n`` (a dummy node, row n all ``n``) in the free slots."""
    n = indptr.shape[0] - 1
    adj = np.full((n + 1, width), n, np.int32)
    for u in range(n):
        for e in range(indptr[u], min(indptr[u + 1], indptr[u] + width)):
            adj[u, e - indptr[u]] = indices[e]
    return adj


@_jit_parallel
def _bfs_sums(indptr, indices, adj, sources, threads, overflow):
    n = indptr.shape[0] - 1
    width = adj.shape[1]
    k = sources.shape[0]
    sum_d = np.zeros(k, np.int64)
    sum_inv = np.zeros(k)
    chunks = max(1, min(k, threads))
    for c in numba.prange(chunks):
        mark = np.full(n + 1, -1, np.int32)
        queue = np.empty(n + width + 1, np.int32)  # the branch-free loop writes past the last
        for q in range(c, k, chunks):
            mark[n] = q  # the dummy node counts as seen
            s = sources[q]
            mark[s] = q
            queue[0] = s
            lo, hi, tail = 0, 1, 1
            level = 0
            sd = 0
            si = 0.0
            while lo < hi:  # one level: queue[lo:hi]
                for h in range(lo, hi):
                    u = queue[h]
                    for w in range(width):  # fixed trip count: no mispredicted loop exit
                        v = adj[u, w]
                        new = mark[v] != q
                        mark[v] = q
                        queue[tail] = v
                        tail += new
                    if overflow:  # some node has more neighbours than slots: read the rest
                        for e in range(indptr[u] + width, indptr[u + 1]):
                            v = indices[e]
                            new = mark[v] != q
                            mark[v] = q
                            queue[tail] = v
                            tail += new
                level += 1
                count = tail - hi
                sd += level * count
                si += count / level
                lo, hi = hi, tail
            sum_d[q] = sd
            sum_inv[q] = si
    return sum_d, sum_inv


def bfs_sums(indptr, indices, sources, threads=1, adj=None):
    """From each source: the sum of hop distances and of 1/d over the nodes it reaches.

    Level by level (the queue holds one level after the other), so a node costs one mark and
    one queue slot; the sums are taken per level, ``sum L n_L`` and ``sum n_L / L``. The
    neighbours are read from a :func:`padded_adjacency` table (``adj``, built when not given)
    with a branch-free inner loop: every neighbour is written at the queue's tail and the tail
    moves on only for a new node (at 10^5 grains 1.5x faster than branching, and the fixed
    row width another 1.4x). The sources are dealt to ``threads`` parallel chunks (at most
    numba's thread count), each search writing only its own outputs, so the results do not
    depend on the thread count.
    """
    most = int(np.max(np.diff(indptr), initial=0))
    if adj is None:
        adj = padded_adjacency(indptr, indices, min(PAD_WIDTH, max(1, most)))
    return _bfs_sums(indptr, indices, adj, np.asarray(sources, dtype=np.int64), int(threads),
                     most > adj.shape[1])


# --- exact distance histograms, 64 sources to a machine word ------------------------------------

_M1 = np.uint64(0x5555555555555555)
_M2 = np.uint64(0x3333333333333333)
_M4 = np.uint64(0x0F0F0F0F0F0F0F0F)
_H01 = np.uint64(0x0101010101010101)
_ONE = np.uint64(1)


@numba.njit(cache=True, nogil=True, inline="always")
def _popcount(x):
    x = x - ((x >> _ONE) & _M1)
    x = (x & _M2) + ((x >> np.uint64(2)) & _M2)
    x = (x + (x >> np.uint64(4))) & _M4
    return np.int64((x * _H01) >> np.uint64(56))


#: most machine words of sources per node in one sweep of :func:`distance_histograms` (512 sources)
MAX_WORDS = 8


@_jit
def _component_histogram(indptr, indices, lo, hi, hist):
    """Adds to ``hist[d]`` the ordered pairs (s, v) of the component on nodes ``lo .. hi - 1``
    (its neighbour lists stay inside it) at hop distance ``d >= 1``.

    Breadth-first search from ``64 W`` sources at once, one bit each: per level every node ORs
    its neighbours' frontier words, keeps the bits it has not seen and counts them. A level
    costs ``W (2 E + n)`` word operations and a batch as many levels as its sources' largest
    eccentricity, against one pass over the lists per source for a queue search.
    """
    nc = hi - lo
    words = min((nc + 63) // 64, MAX_WORDS)
    front = np.zeros((nc, words), np.uint64)
    nxt = np.zeros((nc, words), np.uint64)
    seen = np.zeros((nc, words), np.uint64)
    acc = np.zeros(words, np.uint64)
    batch = 64 * words
    for b0 in range(0, nc, batch):
        front[:] = 0
        seen[:] = 0
        for k in range(min(batch, nc - b0)):
            bit = _ONE << np.uint64(k % 64)
            front[b0 + k, k // 64] = bit
            seen[b0 + k, k // 64] = bit
        level = 0
        while True:
            level += 1
            total = 0
            for v in range(nc):
                for w in range(words):
                    acc[w] = 0
                for e in range(indptr[lo + v], indptr[lo + v + 1]):
                    u = indices[e] - lo
                    for w in range(words):
                        acc[w] |= front[u, w]
                for w in range(words):
                    new = acc[w] & ~seen[v, w]
                    nxt[v, w] = new
                    seen[v, w] |= new
                    total += _popcount(new)
            if total == 0:
                break
            hist[level] += total
            front, nxt = nxt, front


@_jit
def distance_histograms(indptr, indices, starts, giant):
    """Exact hop-distance histograms of a graph whose components are node ranges:
    component c is nodes ``starts[c] .. starts[c + 1] - 1``.

    Returns ``(pooled, giant_hist)``: ``pooled[d]`` the *unordered* pairs at distance d over
    all components, ``giant_hist`` those of component ``giant`` alone (index 0 holds 0).
    Integer counts, so the metrics made from them do not depend on the search order.
    """
    n = indptr.shape[0] - 1
    pooled = np.zeros(max(n, 1), np.int64)
    giant_hist = np.zeros(max(n, 1), np.int64)
    for c in range(starts.shape[0] - 1):
        lo, hi = starts[c], starts[c + 1]
        if hi - lo < 2:
            continue
        h = giant_hist if c == giant else np.zeros(hi - lo, np.int64)
        if hi - lo == 2:
            h[1] += 2
        else:
            _component_histogram(indptr, indices, lo, hi, h)
        for d in range(min(h.shape[0], hi - lo)):
            pooled[d] += h[d]
    return pooled // 2, giant_hist // 2
