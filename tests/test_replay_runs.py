"""Real (short) quick-scenario runs through the run cache, sweeps, srm and the executors."""

import json

import numpy as np
import pytest

from replay.studies.batch import ensure_runs, is_finished_log, run_log_path
from replay.studies.srm import srm
from replay.studies.sweep import load_sweep, run_sweep
from sim.scenario import load_scenario

SHORT = 0.01  # s of loading: a few frames, enough to exercise the whole path


@pytest.fixture
def spec_file(tmp_path):
    def make(dt_values, durations=(SHORT,)):
        p = tmp_path / "spec.toml"
        p.write_text(f'scenario = "quick"\n[parameters]\n"run.dt_s" = {list(dt_values)}\n'
                     f'"run.duration_s" = {list(durations)}\n"run.frame_interval_s" = [0.002]\n')
        return load_sweep(p)
    return make


def test_run_cache_reuses_a_finished_log(tmp_path, pile_cache, quick_pile):
    s = load_scenario("quick").with_overrides(duration=SHORT, frame_interval=0.002)
    first = ensure_runs([s], runs_dir=tmp_path, cache_dir=pile_cache)[0]
    assert first.error is None and not first.reused and is_finished_log(first.log)
    again = ensure_runs([s], runs_dir=tmp_path, cache_dir=pile_cache)[0]
    assert again.reused and again.log == first.log
    other = s.with_overrides(strength_reduction=1.1)
    assert run_log_path(other, tmp_path) != first.log


def test_sweep_records_a_failed_run_and_resumes(tmp_path, spec_file, pile_cache, quick_pile):
    # dt = 1e-3 s is far above the Hertz limit: that run blows up and is recorded, not fatal
    spec = spec_file([0.0, 1e-3])
    seen = []
    rows = run_sweep(spec, tmp_path / "out", workers=1, cache_dir=pile_cache,
                     on_row=lambda row, n, total: seen.append((n, total)))
    assert len(rows) == 2 and seen[-1] == (2, 2)
    bad = [r for r in rows if r["error"]]
    good = [r for r in rows if not r["error"]]
    assert len(bad) == 1 and "blew up" in bad[0]["error"] and bad[0]["run.dt_s"] == 1e-3
    assert len(good) == 1 and good[0]["frames"] == 6
    # resume: a spec with one more combination runs only that one
    spec2 = spec_file([0.0, 1e-3], durations=(SHORT, 2 * SHORT))
    seen.clear()
    rows2 = run_sweep(spec2, tmp_path / "out", workers=1, cache_dir=pile_cache,
                      on_row=lambda row, n, total: seen.append((n, total)))
    assert len(rows2) == 4 and len(seen) == 2 and seen[-1] == (4, 4)


def test_local_pool_and_dask_cluster_give_identical_rows(tmp_path, spec_file, pile_cache, quick_pile):
    distributed = pytest.importorskip("distributed")
    spec = spec_file([0.0], durations=(SHORT, 1.5 * SHORT))
    local = run_sweep(spec, tmp_path / "local", workers=2, cache_dir=pile_cache)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, env={"NUMBA_NUM_THREADS": "1"}) as cluster:
        dask = run_sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address, cache_dir=pile_cache)
    def strip(rows):  # the log's path names the output folder, which differs
        return [{k: v for k, v in r.items() if k != "log"} for r in rows]
    assert json.dumps(strip(local), sort_keys=True) == json.dumps(strip(dask), sort_keys=True)
    assert all(r["error"] is None for r in local)


def test_srm_on_quick_runs_consistent_bisection(tmp_path, pile_cache, quick_pile):
    """Each run's verdict is read back from its own log's frames (failed = the E probe's followed
    grains not below the threshold in every frame of the last REST_WINDOW of the run), and the
    bisection is consistent with the verdicts: every failed k above every stable one, F_s the
    largest stable k."""
    import math

    from replay.probe_e import REST_WINDOW
    from sim.frame import Frame
    from sim.log import open_log

    base = load_scenario("quick").with_overrides(duration=0.02, frame_interval=0.002)
    result = srm(base, positions=["A"], k_min=1.0, k_max=4.0, tolerance=1.5, velocity_threshold=1e-3,
                 workers=1, runs_dir=tmp_path, cache_dir=pile_cache)
    j = result.to_dict()
    b = result.positions["A"]
    assert b.done and j["positions"]["A"]["runs"] == len(b.history) == len(j["runs"]) >= 1
    for r in j["runs"]:
        with open_log(r["log"]) as log:
            assert log.scenario["strength_reduction"] == r["k"]
            frames = [rec for rec in log.records() if isinstance(rec, Frame)]
        # the followed grains straight from the frames: those within probe_e.radius of E at t = 0
        (ex, ey), radius = base.probe_e_xy, base.probe_e.radius
        p0 = frames[0].particles
        ids = set(p0.id[np.hypot(p0.x - ex, p0.y - ey) <= radius].tolist())
        tail = []
        for f in frames:
            if f.t >= frames[-1].t - REST_WINDOW - 1e-12:
                pick = np.array([i in ids for i in f.particles.id.tolist()])
                tail.append(math.hypot(f.particles.vx[pick].mean(), f.particles.vy[pick].mean()))
        assert r["final_e_speed_m_s"] == pytest.approx(sum(tail) / len(tail), rel=1e-12)
        assert r["failed"] == (max(tail) >= 1e-3)
    stable = [r["k"] for r in j["runs"] if not r["failed"]]
    failed = [r["k"] for r in j["runs"] if r["failed"]]
    assert not stable or not failed or max(stable) < min(failed)
    assert j["fs"] == (max(stable) if stable else None)
    assert all(1.0 <= r["k"] <= 4.0 for r in j["runs"])
    json.dumps(j)