"""Real (short) quick-scenario runs through the run cache, sweeps, srm and the executors."""

import json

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
    base = load_scenario("quick").with_overrides(duration=0.02, frame_interval=0.002)
    result = srm(base, positions=["A"], k_min=1.0, k_max=4.0, tolerance=1.5, velocity_threshold=1e-3,
                 workers=1, runs_dir=tmp_path, cache_dir=pile_cache)
    j = result.to_dict()
    b = result.positions["A"]
    assert b.done and j["positions"]["A"]["runs"] == len(b.history) >= 1
    for r in j["runs"]:
        assert r["failed"] == (r["final_e_speed_m_s"] > 1e-3)
    if b.history[0] == (1.0, True):  # still moving at k = 1 when the short run ends: F_s < k_min
        assert j["fs"] is None and len(b.history) == 1
    else:
        assert 1.0 <= j["fs"] <= 4.0
    json.dumps(j)
