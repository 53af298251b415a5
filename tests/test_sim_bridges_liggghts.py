"""The LIGGGHTS bridge: dumps -> frame log; its metrics equal networkx computed straight from the dumps.

Fast tests use dumps written here in LIGGGHTS 3.8's text format (the layout below is what
``liggghts -in`` writes, checked against a real run); the last test runs LIGGGHTS itself when
it is installed (Debian: ``apt-get install liggghts``).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import threading
import time
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from monitor.online import Monitor
from monitor.regions import Region, RegionLayout
from sim.bridges.liggghts import write_log
from sim.log import open_log
from sim.scenario import Scenario, load_scenario
from slopewatch.cli import main

ATOM_HEADER = "id type x y z vx vy vz omegax omegay omegaz radius"
BOUNDS = ((-0.05, 0.05), (-0.0015, 0.0015), (-0.03, 0.03))  # the quick box in x-z, one grain deep


def _dump(path: Path, step: int, kind: str, columns: str, rows: list[list[float]], flags="ff pp ff") -> None:
    bounds = "\n".join(f"{lo:g} {hi:g}" for lo, hi in BOUNDS)
    body = "".join(" ".join(f"{v:.10g}" for v in r) + " \n" for r in rows)
    what = "ATOMS" if kind == "ATOMS" else "ENTRIES"
    path.write_text(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF {what}\n{len(rows)}\n"
                    f"ITEM: BOX BOUNDS {flags}\n{bounds}\nITEM: {what} {columns} \n{body}")


def write_dumps(folder: Path, frames: int = 4, seed: int = 0, every: int = 500, delay: float = 0.0):
    """A hexagonal pile in the quick scenario's frame (x, z), ids shuffled, moving a little;
    pairs: lattice neighbours with random forces of both signs, one duplicate row, one
    touching pair with zero force, and one periodic-flag row per frame."""
    from monitor.synthetic import _lattice, lattice_pairs

    folder.mkdir(parents=True, exist_ok=True)
    s = load_scenario("quick")
    spacing = s.pile.particle_diameter
    xy = _lattice(s, spacing)  # every site of the pile outline, up to its top
    rng = np.random.default_rng(seed)
    ids = rng.permutation(np.arange(100, 100 + len(xy)))  # LIGGGHTS ids: not 0..N-1, not in order
    pairs = lattice_pairs(xy, spacing)
    r = spacing / 2 * 1.005  # a small overlap at the lattice spacing
    for k in range(frames):
        step = k * every
        pos = xy + rng.normal(0, 1e-5, xy.shape) * k
        vel = rng.normal(0, 1e-3, xy.shape)
        om = rng.normal(0, 1.0, len(xy))
        atoms = [[ids[a], 1, pos[a, 0], 0.0, pos[a, 1], vel[a, 0], 0.0, vel[a, 1], 0.0, om[a], 0.0, r]
                 for a in range(len(xy))]
        chosen = rng.random(len(pairs)) < 0.8
        keep = pairs[chosen]
        rows = []
        for n, (a, b) in enumerate(keep):
            branch = np.array([pos[a, 0] - pos[b, 0], 0.0, pos[a, 1] - pos[b, 1]])
            nrm = branch / np.linalg.norm(branch)
            tang = np.array([-nrm[2], 0.0, nrm[0]])
            fn = rng.normal(0.5, 1.0) if n else 0.0  # the first pair touches with no force
            f = fn * nrm + rng.normal(0, 0.2) * tang
            rows.append([pos[a, 0], 0.0, pos[a, 1], pos[b, 0], 0.0, pos[b, 1], ids[a], ids[b], 0, *f])
        rows.append(rows[1])  # written twice (two processors)
        # a pair across the periodic y boundary: pos2 is the image on the other side
        a, b = pairs[~chosen][0]
        y1 = BOUNDS[1][0] + 1e-4
        rows.append([pos[a, 0], y1, pos[a, 1], pos[b, 0], y1 + 0.003, pos[b, 1], ids[a], ids[b], 1, 0.3, 0.0, 0.1])
        if delay:
            time.sleep(delay)
        _dump(folder / f"atoms.{step}.dump", step, "ATOMS", ATOM_HEADER, atoms)
        _dump(folder / f"pairs.{step}.dump", step, "ENTRIES", " ".join(f"c_pc[{c}]" for c in range(1, 13)), rows)
    return ids


def _rows(path: Path) -> tuple[int, list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    return int(lines[1]), lines[8].split()[2:], np.array([[float(v) for v in ln.split()] for ln in lines[9:]])


def networkx_from_dumps(folder: Path, rule: str) -> list[dict[str, float]]:
    """Whole-network metrics per frame computed straight from the dump text with networkx."""
    out = []
    order = None
    for atoms in sorted(folder.glob("atoms.*.dump"), key=lambda p: int(p.name.split(".")[1])):
        step, cols, a = _rows(atoms)
        _, _, p = _rows(folder / f"pairs.{step}.dump")
        if order is None:  # 0..N-1 in first-frame order
            order = {int(v): k for k, v in enumerate(a[:, cols.index("id")])}
        g = nx.Graph()
        g.add_nodes_from(range(len(order)))
        for row in p:
            p1, p2, f = row[0:3], row[3:6], row[9:12]
            d = p1 - p2
            if row[8]:  # periodic in y, box 3 mm deep
                d[1] -= round(d[1] / 0.003) * 0.003
            fn = float(f @ d) / math.sqrt(float(d @ d))
            radius = 2 * a[0, cols.index("radius")]
            touching = radius >= math.sqrt(float(d @ d)) or np.any(f != 0)
            if touching and (fn > 0 if rule == "compressive" else fn != 0):
                g.add_edge(order[int(row[6])], order[int(row[7])])
        pooled = pairs = 0.0
        for c in nx.connected_components(g):
            if len(c) > 1:
                m = len(c) * (len(c) - 1) / 2
                pooled += nx.average_shortest_path_length(g.subgraph(c)) * m
                pairs += m
        out.append({"t": step, "edges": g.number_of_edges(), "avg_degree": 2 * g.number_of_edges() / len(g),
                    "clustering": nx.average_clustering(g), "avg_shortest_path": pooled / pairs if pairs else math.nan})
    return out


def _whole_box(scenario: Scenario) -> RegionLayout:
    b = scenario.box
    poly = [[b.x_min - 1, b.y_floor - 1], [b.x_max + 1, b.y_floor - 1], [b.x_max + 1, 1], [b.x_min - 1, 1]]
    return RegionLayout((Region("all", np.array(poly)),), "all")


def monitored(log: Path, rule: str) -> list[dict[str, float]]:
    with open_log(log) as lf:
        scenario = Scenario.from_dict(lf.scenario)
        mon = Monitor(scenario, edge_rule=rule, regions=_whole_box(scenario))
        return [{"t": r.t, **e.metrics.to_dict()} for r in lf.records() for e in mon.process(r)
                if e.type == "metrics"]


def _same_metrics(got, want, timestep):
    assert len(got) == len(want) and len(got) > 1
    for g, w in zip(got, want):
        assert g["t"] == pytest.approx(w["t"] * timestep)
        assert g["edges"] == w["edges"]
        for name in ("avg_degree", "clustering", "avg_shortest_path"):
            assert g[name] == pytest.approx(w[name], rel=1e-12, nan_ok=True), name


@pytest.mark.parametrize("rule", ["compressive", "all"])
def test_metrics_of_a_converted_run_equal_networkx_from_the_dumps(tmp_path, rule, runner):
    write_dumps(tmp_path / "dumps")
    log = tmp_path / "run.mcap"
    result = runner.invoke(main, ["log", "from-liggghts", str(tmp_path / "dumps"), "--timestep", "1e-6",
                                  "--out", str(log), "--scenario", "quick"])
    assert result.exit_code == 0, result.output
    _same_metrics(monitored(log, rule), networkx_from_dumps(tmp_path / "dumps", rule), 1e-6)


def test_conversion_rules(tmp_path):
    ids = write_dumps(tmp_path / "dumps", frames=2)
    log = tmp_path / "run.mcap"
    assert write_log(tmp_path / "dumps", log, load_scenario("quick"), timestep=2e-6) == 2
    _, cols, a = _rows(tmp_path / "dumps" / "atoms.500.dump")
    _, _, p = _rows(tmp_path / "dumps" / "pairs.500.dump")
    with open_log(log) as lf:
        frames = list(lf.frames())
        probes = [r for r in lf.records() if type(r).__name__ == "ProbeSample"]
        assert lf.scenario["run"]["frame_interval"] == pytest.approx(1e-3)
    f = frames[1]
    assert f.t == pytest.approx(500 * 2e-6) and f.index == 1
    order = {int(v): k for k, v in enumerate(ids)}  # first-frame row order = the ids as written
    got = f.particles
    row = {order[int(v)]: k for k, v in enumerate(a[:, cols.index("id")])}
    k = np.array([row[i] for i in got.id])
    f32 = lambda v: v.astype(np.float32).astype(np.float64)  # a version-2 log stores float32
    np.testing.assert_array_equal(got.x, f32(a[k, cols.index("x")]))
    np.testing.assert_array_equal(got.y, f32(a[k, cols.index("z")]))
    np.testing.assert_array_equal(got.vy, f32(a[k, cols.index("vz")]))
    np.testing.assert_array_equal(got.omega, f32(-a[k, cols.index("omegay")]))  # spin about -y = +z'
    c = f.contacts
    assert (c.i < c.j).all() and len(np.unique(c.i.astype(np.int64) * 10**6 + c.j)) == len(c)
    assert len(c) == len(p) - 1  # the duplicate row once; the zero-force pair kept (it touches)
    assert (c.fn_contact >= 0).all() and np.allclose(c.fn, c.fn_contact + c.fn_bond) and not c.bonded.any()
    # a pair by hand: fn along the branch vector, ft the rest
    r = p[5]
    d = r[0:3] - r[3:6]
    n = d / np.linalg.norm(d)
    i, j = sorted((order[int(r[6])], order[int(r[7])]))
    m = np.flatnonzero((c.i == i) & (c.j == j))[0]
    assert c.fn[m] == pytest.approx(r[9:12] @ n)
    assert c.ft[m] == pytest.approx(np.linalg.norm(r[9:12] - (r[9:12] @ n) * n))
    # the periodic row: its branch is the minimum image, so fn is F along the in-plane branch
    r = p[-1]
    d = np.array([r[0] - r[3], 0.0, r[2] - r[5]])
    i, j = sorted((order[int(r[6])], order[int(r[7])]))
    m = np.flatnonzero((c.i == i) & (c.j == j))[0]
    assert r[8] == 1 and c.fn[m] == pytest.approx(r[9:12] @ d / np.linalg.norm(d))
    assert len(probes) == 2 and probes[0].n > 0


def test_geometry_is_inferred_from_the_first_frame(tmp_path):
    write_dumps(tmp_path / "dumps", frames=2)
    log = tmp_path / "run.mcap"
    write_log(tmp_path / "dumps", log, None, timestep=1e-6)
    quick = load_scenario("quick")
    with open_log(log) as lf:
        s = Scenario.from_dict(lf.scenario)
    d = quick.pile.particle_diameter
    assert s.name == "liggghts" and s.box.width == pytest.approx(0.1) and s.box.height == pytest.approx(0.06)
    assert s.pile.particle_diameter == pytest.approx(d, rel=0.02)
    assert abs(s.pile_top_y - quick.pile_top_y) < d
    assert abs(s.pile.crest_x - quick.pile.crest_x) < 2 * d
    assert abs(s.pile.slope_angle_deg - quick.pile.slope_angle_deg) < 10


def test_follow_converts_dumps_as_they_appear(tmp_path):
    """Dumps written one by one (0.3 s apart) while the bridge follows: the same log as offline."""
    folder = tmp_path / "live"
    writer = threading.Thread(target=write_dumps, args=(folder,), kwargs={"frames": 3, "delay": 0.3})
    folder.mkdir()
    writer.start()
    seen: list[tuple[int, float]] = []
    n = write_log(folder, tmp_path / "live.mcap", load_scenario("quick"), timestep=1e-6, follow=True,
                  idle=1.0, poll=0.05, on_frame=lambda f: seen.append((f.index, time.monotonic())))
    writer.join()
    write_log(folder, tmp_path / "offline.mcap", load_scenario("quick"), timestep=1e-6)
    assert n == 3 and [i for i, _ in seen] == [0, 1, 2]
    assert seen[1][1] - seen[0][1] > 0.15  # frame 0 went out before the last dump existed
    with open_log(tmp_path / "live.mcap") as a, open_log(tmp_path / "offline.mcap") as b:
        fa, fb = list(a.frames()), list(b.frames())
        assert a.finished and a.run_end.status == "finished"
    for x, y in zip(fa, fb):
        np.testing.assert_array_equal(x.particles.x, y.particles.x)
        np.testing.assert_array_equal(x.contacts.fn, y.contacts.fn)


def _single_line_error(result, *needles):
    assert result.exit_code == 1
    assert result.exception is None or isinstance(result.exception, SystemExit)  # no traceback
    err = result.stderr.strip()
    assert err.startswith("Error: ") and len(err.splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err


def test_unreadable_layouts_are_one_line_naming_the_column(tmp_path, runner):
    folder = tmp_path / "d"
    write_dumps(folder, frames=2)
    args = ["log", "from-liggghts", str(folder), "--timestep", "1e-6", "--out", str(tmp_path / "o.mcap")]
    atoms = folder / "atoms.0.dump"
    text = atoms.read_text()
    atoms.write_text(text.replace(" omegay ", " omegaq "))
    _single_line_error(runner.invoke(main, args), "atoms.0.dump", "'omegay'")
    atoms.write_text(text.replace(" x y z ", " xs ys zs "))
    _single_line_error(runner.invoke(main, args), "'xs'")
    atoms.write_text(text)
    pairs = folder / "pairs.500.dump"
    ptext = pairs.read_text()
    lines = ptext.splitlines()
    lines[8] += "c_pc[13]"  # compute pair/gran/local with one more keyword: 13 columns
    pairs.write_text("\n".join(lines[:9] + [ln + "0" for ln in lines[9:]]) + "\n")
    _single_line_error(runner.invoke(main, args), "pairs.500.dump", "'c_pc[13]'")
    pairs.write_text(ptext.replace("c_pc[12] \n", "c_pc[12] c_pc[13] \n"))
    _single_line_error(runner.invoke(main, args), "pairs.500.dump", "12 values", "13 columns")
    pairs.write_text(ptext.replace("c_pc[3]", "c_other[3]"))
    _single_line_error(runner.invoke(main, args), "'c_other[3]'")
    pairs.write_text(ptext[: len(ptext) // 2])
    _single_line_error(runner.invoke(main, args), "pairs.500.dump", "rows")
    pairs.unlink()
    _single_line_error(runner.invoke(main, args), "step 500 has no pair dump")
    _single_line_error(runner.invoke(main, ["log", "from-liggghts", str(tmp_path / "none"), "--timestep", "1e-6",
                                            "--out", str(tmp_path / "o.mcap")]), "not a folder")


LIGGGHTS = shutil.which("liggghts") or shutil.which("lmp_liggghts")


@pytest.mark.skipif(LIGGGHTS is None, reason="LIGGGHTS is not installed (Debian: apt-get install liggghts)")
def test_a_liggghts_run_converts_and_its_metrics_equal_networkx(tmp_path):
    """20 spheres settling on a floor for 2000 steps (about a second of LIGGGHTS)."""
    from tests.liggghts_inputs import settling_input

    (tmp_path / "in.settle").write_text(settling_input())
    subprocess.run([LIGGGHTS, "-in", "in.settle"], cwd=tmp_path, check=True, capture_output=True, timeout=120)
    log = tmp_path / "run.mcap"
    n = write_log(tmp_path, log, None, timestep=1e-6)
    assert n == 11
    for rule in ("compressive", "all"):
        want = networkx_from_dumps(tmp_path, rule)
        assert any(w["edges"] for w in want)
        _same_metrics(monitored(log, rule), want, 1e-6)


@pytest.mark.skipif(LIGGGHTS is None, reason="LIGGGHTS is not installed (Debian: apt-get install liggghts)")
def test_a_running_liggghts_simulation_is_followed_live(tmp_path, quick_pile, cli_cache):
    """The example input on the quick pile, 0.02 s of loading (a few seconds of LIGGGHTS): the
    bridge follows the dumps while LIGGGHTS writes them and ends when the run has gone idle."""
    import os
    import sys

    root = Path(__file__).parents[1]
    run = tmp_path / "run"
    out = subprocess.run([sys.executable, str(root / "examples" / "liggghts" / "make_input.py"), "--scenario",
                          "quick", "--plate", "B", "--out", str(run), "--duration", "0.02", "--settle", "0.005"],
                         check=True, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(root), "NUMBA_NUM_THREADS": "1"})
    timestep = float(out.stdout.split("--timestep ")[1].split()[0])
    with open(run / "liggghts.out", "wb") as screen:
        proc = subprocess.Popen([LIGGGHTS, "-in", "in.slope"], cwd=run, stdout=screen, stderr=subprocess.STDOUT)
        seen: list[float] = []
        try:
            n = write_log(run, tmp_path / "live.mcap", load_scenario("quick"), timestep=timestep, follow=True,
                          idle=2.0, poll=0.05, on_frame=lambda f: seen.append(time.monotonic()))
        finally:
            proc.wait(timeout=300)
    assert proc.returncode == 0
    dumps = len(list(run.glob("atoms.*.dump")))
    assert n == dumps == 21
    with open_log(tmp_path / "live.mcap") as lf:
        assert lf.finished and lf.frame_count == dumps
    # frames went out as LIGGGHTS wrote them, not all at once at the end
    assert seen[-1] - seen[0] > 0.5
