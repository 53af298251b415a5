"""Synthetic frames for tests and benchmarks: a dense hexagonal pile and a staged "crack".

Not physics: a stand-in with the right size and topology (the paper's 1637 grains and about
3500 contacts) so the monitor can be tested and timed without the simulator. The lattice is
packed into the scenario's pile outline (flat top, then the slope face) with its spacing
chosen so that ``n_particles`` grains fit; a random subset of the lattice neighbours carries
forces, as in a real pile where only part of the touching pairs are loaded.

Examples
--------
>>> from sim.scenario import load_scenario
>>> f = hex_pile_frame(load_scenario("paper"), seed=0)
>>> len(f.particles), 3300 < len(f.contacts) < 3700
(1637, True)
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from sim.frame import Contacts, Frame, Particles, ProbeSample, RunEnd
from sim.scenario import Scenario


def _lattice(scenario: Scenario, spacing: float) -> np.ndarray:
    box, r = scenario.box, spacing / 2
    row_h = spacing * math.sqrt(3) / 2
    pts = []
    y = box.y_floor + r
    row = 0
    while y <= scenario.pile_top_y - r + 1e-12:
        x = box.x_min + r + (r if row % 2 else 0.0)
        while x <= box.x_max - r:
            if y <= scenario.surface_y(x) - r + 1e-12:
                pts.append((x, y))
            x += spacing
        y += row_h
        row += 1
    return np.array(pts, dtype=np.float64).reshape(-1, 2)


def hex_pile_positions(scenario: Scenario, n_particles: int = 1637) -> tuple[np.ndarray, float]:
    """Hexagonal lattice sites inside the pile outline, lowest first: ``((n, 2) m, spacing m)``.

    The spacing is the largest (searched in 0.1 % steps from the grain diameter down) at which
    at least ``n_particles`` sites fit; the highest surplus sites are dropped.
    """
    spacing = scenario.pile.particle_diameter
    for _ in range(2000):
        pts = _lattice(scenario, spacing)
        if len(pts) >= n_particles:
            order = np.lexsort((pts[:, 0], pts[:, 1]))
            return pts[order[:n_particles]], spacing
        spacing *= 0.999
    raise ValueError(f"cannot fit {n_particles} grains into the pile outline")


def lattice_pairs(xy: np.ndarray, spacing: float) -> np.ndarray:
    """Neighbour pairs ``i < j`` within 1.01 spacing, ``(M, 2)`` int64 (grid hashing)."""
    cell = np.floor(xy / spacing).astype(np.int64)
    buckets: dict[tuple[int, int], list[int]] = {}
    for k, (cx, cy) in enumerate(cell):
        buckets.setdefault((int(cx), int(cy)), []).append(k)
    out = []
    lim = (1.01 * spacing) ** 2
    for k, (cx, cy) in enumerate(cell):
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for m in buckets.get((int(cx) + dx, int(cy) + dy), ()):
                    if m > k and np.sum((xy[m] - xy[k]) ** 2) <= lim:
                        out.append((k, m))
    return np.array(sorted(out), dtype=np.int64).reshape(-1, 2)


def crosses(xy: np.ndarray, pairs: np.ndarray, a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
    """Which pair segments cross the segment a-b, ``(M,)`` bool (proper intersection)."""
    p, q = xy[pairs[:, 0]], xy[pairs[:, 1]]
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)

    def orient(u, v, w):
        return np.sign((v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1])
                       - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0]))

    return ((orient(p, q, a) != orient(p, q, b)) & (orient(a, b, p) != orient(a, b, q)))


def hex_pile_frame(scenario: Scenario, n_particles: int = 1637, contacts: int = 3487,
                   seed: int = 0, index: int = 0, t: float = 0.0) -> Frame:
    """One synthetic frame: ``n_particles`` grains on the lattice, ``contacts`` loaded pairs.

    Normal forces are exponential (mean 1 N, compressive); a third of the pairs are bonded
    and of those half are in tension (``fn < 0``).
    """
    xy, spacing = hex_pile_positions(scenario, n_particles)
    pairs = lattice_pairs(xy, spacing)
    rng = np.random.default_rng(seed)
    keep = np.sort(rng.choice(len(pairs), size=min(contacts, len(pairs)), replace=False))
    return _frame(xy, pairs[keep], rng, scenario.pile.particle_diameter / 2, index, t)


def scaled_pile_frame(scenario: Scenario, factor: float, seed: int = 0, index: int = 0,
                      t: float = 0.0) -> Frame:
    """A synthetic frame of a slope ``factor`` times the paper pile's grains: the scenario's box
    and pile outline scaled by ``sqrt(factor)`` both ways, the same grain size, about
    ``factor * 1637`` lattice sites and ``factor * 3487`` loaded pairs (the same 2.13 per
    grain as :func:`hex_pile_frame`). Vectorised, for 10^5 grains and more.
    """
    from dataclasses import replace

    k = math.sqrt(factor)
    box = replace(scenario.box, width=scenario.box.width * k, height=scenario.box.height * k)
    crest = box.x_min + (scenario.pile.crest_x - scenario.box.x_min) * k
    big = replace(scenario, box=box, pile=replace(scenario.pile, height=scenario.pile.height * k,
                                                  crest_x=crest))
    n_target = int(round(1637 * factor))
    spacing = scenario.pile.particle_diameter * math.sqrt(len(_lattice_fast(big, scenario.pile.particle_diameter)[0])
                                                         / n_target)
    for _ in range(50):
        xy, row, col = _lattice_fast(big, spacing)
        if len(xy) >= n_target:
            break
        spacing *= 0.998
    order = np.lexsort((xy[:, 0], xy[:, 1]))[:n_target]
    order.sort()
    xy, row, col = xy[order], row[order], col[order]
    pairs = _hex_pairs(row, col)
    rng = np.random.default_rng(seed)
    keep = np.sort(rng.choice(len(pairs), size=min(int(round(3487 * factor)), len(pairs)), replace=False))
    return _frame(xy, pairs[keep], rng, scenario.pile.particle_diameter / 2, index, t)


def _lattice_fast(scenario: Scenario, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hex lattice sites inside the pile outline (row by row), with their row and column."""
    box, r = scenario.box, spacing / 2
    row_h = spacing * math.sqrt(3) / 2
    tan = math.tan(math.radians(scenario.pile.slope_angle_deg))
    rows = int(math.floor((scenario.pile_top_y - r - box.y_floor - r) / row_h + 1e-9)) + 1
    xs, ys, rs, cs = [], [], [], []
    for row in range(rows):
        y = box.y_floor + r + row * row_h
        x0 = box.x_min + r + (r if row % 2 else 0.0)
        cols = np.arange(int(math.floor((box.x_max - r - x0) / spacing + 1e-9)) + 1)
        x = x0 + cols * spacing
        surface = np.maximum(box.y_floor, scenario.pile_top_y - np.maximum(x - scenario.pile.crest_x, 0.0) * tan)
        inside = y <= surface - r + 1e-12
        xs.append(x[inside])
        ys.append(np.full(int(inside.sum()), y))
        rs.append(np.full(int(inside.sum()), row))
        cs.append(cols[inside])
    xy = np.column_stack((np.concatenate(xs), np.concatenate(ys)))
    return xy, np.concatenate(rs).astype(np.int64), np.concatenate(cs).astype(np.int64)


def _hex_pairs(row: np.ndarray, col: np.ndarray) -> np.ndarray:
    """Nearest-neighbour pairs ``i < j`` of hex lattice sites given by row and column (odd rows
    shifted half a spacing right), ``(M, 2)`` int64, sorted."""
    key = row * (int(col.max()) + 2) + col
    stride = int(col.max()) + 2
    order = np.argsort(key)
    skey = key[order]
    out = []
    odd = row % 2
    for dr, dc in ((0, 1), (1, None), (1, "next")):
        if dc is None:
            c2 = col - (1 - odd)     # upper-left neighbour
        elif dc == "next":
            c2 = col + odd           # upper-right neighbour
        else:
            c2 = col + dc
        want = (row + dr) * stride + c2
        pos = np.clip(np.searchsorted(skey, want), 0, len(skey) - 1)
        hit = (skey[pos] == want) & (c2 >= 0)
        i = np.flatnonzero(hit)
        j = order[pos[hit]]
        out.append(np.column_stack((np.minimum(i, j), np.maximum(i, j))))
    pairs = np.concatenate(out)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _frame(xy, pairs, rng, radius, index, t) -> Frame:
    n, m = len(xy), len(pairs)
    fn_c = rng.exponential(1.0, m)
    bonded = (rng.random(m) < 1 / 3).astype(np.uint8)
    fn_b = np.where(bonded == 1, rng.normal(0.0, 1.0, m), 0.0)
    fn_b = np.where((bonded == 1) & (fn_b < 0), fn_b - fn_c, fn_b)  # tension wins where negative
    particles = Particles.from_arrays(id=np.arange(n), x=xy[:, 0], y=xy[:, 1], vx=np.zeros(n),
                                      vy=np.zeros(n), omega=np.zeros(n), radius=np.full(n, radius))
    contacts_ = Contacts.from_arrays(i=pairs[:, 0], j=pairs[:, 1], fn=fn_c + fn_b, fn_contact=fn_c,
                                     fn_bond=fn_b, ft=np.abs(rng.normal(0, 0.3, m)), bonded=bonded)
    return Frame(index=index, t=t, particles=particles, contacts=contacts_)


def crack_run(scenario: Scenario, frames: int = 120, crack_frame: int = 80, flicker: float = 0.02,
              n_particles: int = 1637, contacts: int = 3487, seed: int = 0,
              frame_interval: float = 0.001) -> Iterator:
    """A synthetic record stream with a crack opening below the crest at ``crack_frame``.

    Each frame loses a random ``flicker`` fraction of its pairs for that frame only (debris
    making and breaking contacts); from ``crack_frame`` on, every pair crossing a segment from
    the flat top just left of the crest down at 63 degrees (about 25 mm long, so it ends inside
    region II and paths must go round it) is gone. A :class:`ProbeSample` per frame has its most
    negative ``vy`` at ``crack_frame + 5``. Ends with :class:`RunEnd`.

    Yields
    ------
    Frame, ProbeSample and finally RunEnd records, in write order.
    """
    xy, spacing = hex_pile_positions(scenario, n_particles)
    pairs = lattice_pairs(xy, spacing)
    rng = np.random.default_rng(seed)
    pairs = pairs[np.sort(rng.choice(len(pairs), size=min(contacts, len(pairs)), replace=False))]
    x0 = scenario.pile.crest_x - 0.010
    y0 = scenario.pile_top_y + spacing
    length = 0.028
    ang = math.radians(63.0)
    cut = crosses(xy, pairs, (x0, y0), (x0 + length * math.cos(ang), y0 - length * math.sin(ang)))
    for k in range(frames):
        t = k * frame_interval
        alive = rng.random(len(pairs)) >= flicker
        if k >= crack_frame:
            alive &= ~cut
        yield _frame(xy, pairs[alive], rng, scenario.pile.particle_diameter / 2, k, t)
        vy = -0.05 if k == crack_frame + 5 else -0.001 * rng.random()
        yield ProbeSample(t=t, vx=0.0, vy=vy, n=10)
    yield RunEnd(t=(frames - 1) * frame_interval, frames=frames, status="finished")


def write_crack_log(target, scenario: Scenario, pace: float | None = None, on_frame=None, **kwargs) -> int:
    """Write :func:`crack_run` as a frame log through :class:`sim.log.LogWriter`.

    Parameters
    ----------
    target : path, ``"-"`` or binary file
    pace : float, optional
        Wall seconds between frames (a stand-in for the simulator's speed); None = no wait.
    on_frame : callable(frame, wall_time), optional
        Called right after each frame is flushed (``time.time()``), e.g. to log flush times.
    **kwargs
        Passed to :func:`crack_run`.

    Returns
    -------
    int
        Frames written.
    """
    import time

    from sim.log import LogWriter

    frames = 0
    with LogWriter(target, scenario.to_dict(), "synthetic") as writer:
        for record in crack_run(scenario, **kwargs):
            if isinstance(record, Frame) and pace:
                time.sleep(pace)
            writer.write_record(record)
            if isinstance(record, Frame):
                frames += 1
                if on_frame is not None:
                    on_frame(record, time.time())
    return frames


def main(argv: list[str] | None = None) -> None:
    """``python -m monitor.synthetic OUT [PACE_S] [FRAMES] [CRACK_FRAME]``: write a crack log
    (a writer process for live tests and the latency benchmark); prints ``index wall_time``
    per flushed frame on stderr."""
    import sys

    from sim.scenario import load_scenario

    args = sys.argv[1:] if argv is None else argv
    pace = float(args[1]) if len(args) > 1 else None
    frames = int(args[2]) if len(args) > 2 else 120
    crack = int(args[3]) if len(args) > 3 else 80

    def note(frame, wall):
        print(f"{frame.index} {wall:.6f}", file=sys.stderr, flush=True)

    write_crack_log(args[0], load_scenario("paper"), pace=pace, on_frame=note, frames=frames,
                    crack_frame=crack)


if __name__ == "__main__":
    main()
