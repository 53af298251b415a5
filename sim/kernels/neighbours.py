"""Verlet neighbour list built with a cell list (cost linear in N), and the gather index.

The list is *half* and canonical: every pair ``i < j`` whose centres are closer than
``r_i + r_j + skin``, sorted by ``i`` then ``j`` (so it does not depend on the cell grid), in
CSR form: row ``i`` is ``pair_j[ptr[i]:ptr[i+1]]``. It stays valid until some grain has moved
more than ``skin / 2`` since the build. Per-pair history (the tangential overlap) lives in
arrays parallel to the list and is carried to the next list by :func:`carry_pair_arrays`.

The gather index lets each particle sum the forces of its pairs without write races: for
particle k, ``codes[gptr[k]:gptr[k+1]]`` are ``2 p`` (k is ``i`` of pair p) or ``2 p + 1``
(k is ``j``), in increasing order of the partner's id -- a fixed summation order.
:func:`slot_index` turns the gather indexes of the pairs and of the bonds into one run of
slots per particle, which the step's first pass fills and its second sums front to back
(contiguous reads, the same order); :func:`pair_bonds` says which bond goes with which pair.
"""

from __future__ import annotations

import numpy as np

from ._jit import jit
from .sort import insertion_sort


@jit
def build_pairs(pos, radius, skin):
    """Half neighbour list of the ``(N, 2)`` positions (m) with radii ``(N,)`` and ``skin`` (m).

    Returns ``(ptr (N+1,) int64, pair_i (P,) int32, pair_j (P,) int32)``.
    """
    n = pos.shape[0]
    ptr = np.zeros(n + 1, np.int64)
    if n == 0:
        return ptr, np.empty(0, np.int32), np.empty(0, np.int32)
    x0 = pos[0, 0]
    x1 = x0
    y0 = pos[0, 1]
    y1 = y0
    r_max = 0.0
    for k in range(n):
        x0 = min(x0, pos[k, 0])
        x1 = max(x1, pos[k, 0])
        y0 = min(y0, pos[k, 1])
        y1 = max(y1, pos[k, 1])
        r_max = max(r_max, radius[k])
    h = 2.0 * r_max + skin
    nx = int((x1 - x0) / h) + 1
    ny = int((y1 - y0) / h) + 1
    cell = np.empty(n, np.int64)
    start = np.zeros(nx * ny + 1, np.int64)
    for k in range(n):
        cx = min(int((pos[k, 0] - x0) / h), nx - 1)
        cy = min(int((pos[k, 1] - y0) / h), ny - 1)
        cell[k] = cy * nx + cx
        start[cell[k] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    members = np.empty(n, np.int64)
    for k in range(n):
        members[fill[cell[k]]] = k
        fill[cell[k]] += 1
    # two passes over the 3x3 cell neighbourhoods: count, then fill
    for rep in range(2):
        if rep == 1:
            for k in range(n):
                ptr[k + 1] += ptr[k]
            pj = np.empty(ptr[n], np.int32)
            pi = np.empty(ptr[n], np.int32)
        for i in range(n):
            cx = cell[i] % nx
            cy = cell[i] // nx
            m = 0
            for oy in range(max(cy - 1, 0), min(cy + 2, ny)):
                for ox in range(max(cx - 1, 0), min(cx + 2, nx)):
                    c = oy * nx + ox
                    for s in range(start[c], start[c + 1]):
                        j = members[s]
                        if j <= i:
                            continue
                        cut = radius[i] + radius[j] + skin
                        dx = pos[j, 0] - pos[i, 0]
                        dy = pos[j, 1] - pos[i, 1]
                        if dx * dx + dy * dy < cut * cut:
                            if rep == 0:
                                ptr[i + 1] += 1
                            else:
                                pj[ptr[i] + m] = j
                                pi[ptr[i] + m] = i
                                m += 1
            if rep == 1:
                # sort the row: the list must not depend on the cell grid
                insertion_sort(pj, ptr[i], ptr[i] + m)
    return ptr, pi, pj


@jit
def gather_index(n, pair_i, pair_j):
    """CSR from particles to their pairs: ``(gptr (n+1,) int64, codes (2P,) int64)``."""
    gptr = np.zeros(n + 1, np.int64)
    for p in range(pair_i.shape[0]):
        gptr[pair_i[p] + 1] += 1
        gptr[pair_j[p] + 1] += 1
    for k in range(n):
        gptr[k + 1] += gptr[k]
    fill = gptr[:-1].copy()
    codes = np.empty(gptr[n], np.int64)
    # pairs are sorted by (i, j), so for each particle the partners come out in increasing
    # id: first the rows i < k (k is j), then k's own row (k is i, partners j > k)
    for p in range(pair_i.shape[0]):
        i = pair_i[p]
        j = pair_j[p]
        codes[fill[i]] = 2 * p
        fill[i] += 1
        codes[fill[j]] = 2 * p + 1
        fill[j] += 1
    return gptr, codes


@jit
def carry_pair_arrays(old_ptr, old_j, old_vals, new_ptr, new_j, new_vals):
    """Copy the per-pair values ``old_vals (P_old, K)`` of pairs present in both lists into
    ``new_vals (P_new, K)`` (zero elsewhere); rows are sorted, so one merge per row."""
    new_vals[:] = 0.0
    n = new_ptr.shape[0] - 1
    for i in range(n):
        a = old_ptr[i]
        b = old_ptr[i + 1]
        for q in range(new_ptr[i], new_ptr[i + 1]):
            j = new_j[q]
            while a < b and old_j[a] < j:
                a += 1
            if a < b and old_j[a] == j:
                for c in range(new_vals.shape[1]):
                    new_vals[q, c] = old_vals[a, c]


@jit
def max_displacement2(pos, ref):
    """Largest squared displacement of any grain from ``ref``, m^2."""
    d2 = 0.0
    for k in range(pos.shape[0]):
        dx = pos[k, 0] - ref[k, 0]
        dy = pos[k, 1] - ref[k, 1]
        d2 = max(d2, dx * dx + dy * dy)
    return d2


@jit
def slot_index(gptr, gcodes, bptr, bcodes, n_pairs, n_bonds):
    """Where pass 1 writes each pair's and bond's share of the forces for pass 2 to sum.

    Particle k's slots are ``slot_ptr[k]:slot_ptr[k+1]``: its pairs in the order of the gather
    index ``(gptr, gcodes)`` (increasing partner id), then its bonds in the order of
    ``(bptr, bcodes)``, so pass 2 sums a contiguous run in the same order as walking the two
    gather indexes would. Returns ``(slot_ptr (n+1,), pair_slot (P, 2), bond_slot (B, 2))``
    (int64; column 0 the slot of the pair's i, column 1 of its j).
    """
    n = gptr.shape[0] - 1
    slot_ptr = np.zeros(n + 1, np.int64)
    for k in range(n):
        slot_ptr[k + 1] = slot_ptr[k] + (gptr[k + 1] - gptr[k]) + (bptr[k + 1] - bptr[k])
    pair_slot = np.empty((n_pairs, 2), np.int64)
    bond_slot = np.empty((n_bonds, 2), np.int64)
    for k in range(n):
        s = slot_ptr[k]
        for e in range(gptr[k], gptr[k + 1]):
            pair_slot[gcodes[e] >> 1, gcodes[e] & 1] = s
            s += 1
        for e in range(bptr[k], bptr[k + 1]):
            bond_slot[bcodes[e] >> 1, bcodes[e] & 1] = s
            s += 1
    return slot_ptr, pair_slot, bond_slot


@jit
def pair_bonds(ptr, pair_j, bond_ij, bond_status):
    """Which intact bond goes with which pair of the list: ``(pair_bond (P,), lone (L,))``.

    ``pair_bond[p]`` is the bond joining the grains of pair p (``i < j``), -1 for none;
    ``lone`` lists the intact bonds whose grains are not a pair of the list (stretched
    beyond its reach), in bond order. Broken bonds are in neither. int32.
    """
    pair_bond = np.full(pair_j.shape[0], -1, np.int32)
    lone = np.empty(bond_ij.shape[0], np.int32)
    n_lone = 0
    for b in range(bond_ij.shape[0]):
        if bond_status[b] != 0:
            continue
        i = bond_ij[b, 0]
        j = bond_ij[b, 1]
        found = -1
        if 0 <= i < ptr.shape[0] - 1:
            lo = ptr[i]
            hi = ptr[i + 1]
            while lo < hi:  # the row is sorted by j
                mid = (lo + hi) // 2
                if pair_j[mid] < j:
                    lo = mid + 1
                else:
                    hi = mid
            if lo < ptr[i + 1] and pair_j[lo] == j:
                found = lo
        if found >= 0:
            pair_bond[found] = b
        else:
            lone[n_lone] = b
            n_lone += 1
    return pair_bond, lone[:n_lone].copy()
