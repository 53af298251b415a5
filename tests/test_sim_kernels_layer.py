"""The threading layer the engine runs on is the documented one (:mod:`sim.kernels.layer`).

Each case runs in a fresh interpreter: a process starts one threading layer, once, and the
choice must be made before that.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from sim.kernels import layer

# start the engine's threads on a pile big enough to run in parallel, then report
_PROBE = """
import json, os, numba, numpy as np
from sim.engine import Engine, PARALLEL_MIN_PARTICLES
from sim.kernels.layer import active_layer
from sim.scenario import load_scenario
s = load_scenario("quick")
n = PARALLEL_MIN_PARTICLES
x = np.linspace(s.box.x_min + 0.004, s.box.x_max - 0.004, n)
e = Engine(s, np.stack([x, np.full(n, s.box.y_floor + 0.01)], axis=1), np.full(n, 1e-4))
e.advance(2)
# active_layer: a 1-thread engine runs serial kernels and never starts the layer itself
print(json.dumps({"layer": active_layer(), "threads": e.threads, "auto": e._chooser is not None,
                  "wait": os.environ.get("OMP_WAIT_POLICY"), "spin": os.environ.get("GOMP_SPINCOUNT"),
                  "num_threads": numba.config.NUMBA_NUM_THREADS}))
"""


def probe(**env) -> dict:
    clean = {k: v for k, v in os.environ.items()
             if not k.startswith(("NUMBA_THREADING_LAYER", "OMP_", "GOMP_"))}
    clean.update({"NUMBA_NUM_THREADS": "2", **env})
    out = subprocess.run([sys.executable, "-c", _PROBE], env=clean, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def available_layers() -> list[str]:
    """The layers numba can load here, in :data:`layer.PRIORITY` order."""
    code = ("import json\nfrom numba.np.ufunc import parallel as p\nok = []\n"
            "for name, mod in (('omp', 'omppool'), ('workqueue', 'workqueue'), ('tbb', 'tbbpool')):\n"
            "    try:\n        __import__('numba.np.ufunc.' + mod); ok.append(name)\n"
            "    except Exception:\n        pass\nprint(json.dumps(ok))")
    found = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                      check=True).stdout)
    return [name for name in layer.PRIORITY if name in found]


def test_default_layer_is_the_first_available_of_the_documented_order():
    got = probe()
    assert got["layer"] == available_layers()[0]
    assert got["wait"] is None and got["spin"] == layer.SPINCOUNT
    assert got["auto"]  # the thread count is chosen by timing


def test_openmp_is_chosen_over_tbb_when_both_are_there():
    if "omp" not in available_layers():
        pytest.skip("no OpenMP runtime here")
    assert probe()["layer"] == "omp"


def test_a_layer_the_user_names_is_kept():
    got = probe(NUMBA_THREADING_LAYER="workqueue")
    assert got["layer"] == "workqueue" and got["auto"]


def test_one_numba_thread_means_no_choosing():
    got = probe(NUMBA_NUM_THREADS="1")
    assert (got["threads"], got["auto"]) == (1, False)


def advances(chooser, cost: dict, count: int, steps: int = 500) -> list[tuple[int, int, bool]]:
    """Drive ``chooser`` as the engine does through ``count`` advances with the given seconds
    per step of each option; returns its runs."""
    runs = []
    for _ in range(count):
        left = steps
        while left:
            k, n, timed = chooser.plan(left)
            runs.append((k, n, timed))
            if timed:
                chooser.record(k, n, cost[k] * n)
            left -= n
    return runs


def test_thread_chooser_keeps_the_faster_and_probes_the_other():
    c = layer.ThreadChooser(2, probe_every=8, probe_steps=32, warm_steps=4)
    runs = advances(c, {2: 3e-3, 1: 1e-3}, 100)  # one thread 3x cheaper here
    assert runs[:4] == [(2, 4, False), (2, 32, True), (1, 4, False), (1, 32, True)]
    assert c.best == 1
    probes = [r for r in runs[4:] if r[0] == 2]
    assert probes and all(n == 32 and timed for _, n, timed in probes)
    # spaced at least 8 x 32 x 3 steps of the cheaper option apart, at most one advance more
    gaps, run = [], 0
    for k, n, _ in runs[4:]:
        if k == 1:
            run += n
        else:
            gaps.append(run)
            run = 0
    assert all(8 * 32 * 3 <= g < 8 * 32 * 3 + 500 for g in gaps[1:]), gaps
    advances(c, {2: 0.5e-3, 1: 1e-3}, 100)  # the machine got quiet: a probe finds two threads faster
    assert c.best == 2
    c.record(1, 10, 100.0)  # too short to time
    assert c.best == 2
    with pytest.raises(ValueError):
        layer.ThreadChooser(1)


def test_thread_chooser_probing_a_very_slow_option_costs_little():
    # two threads 100x slower than one (a layer whose threads wait badly on a busy machine):
    # warm-up and probes together stay a small share of the time, not whole advances
    c = layer.ThreadChooser(2)
    cost = {2: 100e-3, 1: 1e-3}
    runs = advances(c, cost, 400, steps=1000)
    seconds = {k: sum(cost[k] * n for kk, n, _ in runs if kk == k) for k in cost}
    assert c.best == 1
    assert seconds[2] < 0.05 * seconds[1] + 100e-3 * (4 + 32)  # ~1/32 of the time, plus the first look


def test_the_users_wait_policy_and_layer_order_are_kept():
    got = probe(OMP_WAIT_POLICY="ACTIVE", NUMBA_THREADING_LAYER_PRIORITY="workqueue omp tbb")
    assert (got["layer"], got["wait"]) == ("workqueue", "ACTIVE")


def test_one_thread_runs_serial_kernels_without_the_threading_layer():
    # whichever layer is installed, a 1-thread engine (chosen, set or the only one) steps with
    # the serially compiled kernels and never starts the layer's pool
    code = _PROBE.split("e.advance(2)")[0] + (
        "e.threads = 1\ne.advance(5)\nfrom numba.np.ufunc import parallel\n"
        "print(json.dumps({'started': bool(parallel._is_initialized), 'steps': e.steps}))\n")
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_THREADING_LAYER", "OMP_", "GOMP_"))}
    out = subprocess.run([sys.executable, "-c", code], env={**clean, "NUMBA_NUM_THREADS": "2"},
                         capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"started": False, "steps": 5}
