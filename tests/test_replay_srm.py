import math

import pytest

from replay.studies.srm import Bisection


@pytest.mark.parametrize("critical", [1.0123, 1.12, 1.333, 1.4999])
def test_bisection_converges_to_a_known_critical_value(critical):
    b = Bisection(1.0, 1.5, 0.005)
    n = 0
    while not b.done:
        k = b.next_k()
        b.record(k, k > critical)
        n += 1
    assert b.bracketed
    assert b.stable <= critical < b.failed
    assert b.failed - b.stable <= 0.005
    assert n <= 2 + math.ceil(math.log2(0.5 / 0.005))


def test_bisection_stops_when_not_bracketed():
    b = Bisection(1.0, 1.5, 0.01)
    b.record(b.next_k(), True)  # fails already at k_min
    assert b.done and b.critical is None and not b.bracketed
    b = Bisection(1.0, 1.5, 0.01)
    b.record(b.next_k(), False)
    b.record(b.next_k(), False)  # stable even at k_max
    assert b.done and b.critical == 1.5 and not b.bracketed


@pytest.mark.parametrize("args", [(1.5, 1.0, 0.01), (0.0, 1.0, 0.01), (1.0, 1.5, 0.0)])
def test_bisection_rejects_bad_parameters(args):
    with pytest.raises(ValueError):
        Bisection(*args)


def test_overall_fs_is_the_smallest_and_says_when_unbracketed():
    from replay.studies.srm import SrmResult

    def search(critical, k_max=1.5):
        b = Bisection(1.0, k_max, 0.01)
        while not b.done:
            k = b.next_k()
            b.record(k, critical is not None and k > critical)
        return b

    both = SrmResult({"A": search(1.12), "B": search(1.3)}, rows=[], velocity_threshold=1e-3)
    assert both.fs == both.positions["A"].critical and both.fs_bound == f"{both.fs:g}"
    assert SrmResult({"A": search(0.5), "B": search(1.3)}, [], 1e-3).fs is None
    assert SrmResult({"A": search(0.5), "B": search(1.3)}, [], 1e-3).fs_bound == "< 1"
    assert SrmResult({"B": search(None)}, [], 1e-3).fs_bound == ">= 1.5"


def test_srm_runs_for_the_duration_asked(tmp_path, pile_cache, quick_pile):
    from sim.log import open_log
    from replay.studies.srm import srm

    result = srm("quick", positions=["A"], k_min=1.0, k_max=1.5, tolerance=0.5, duration=0.03,
                 reduce_rolling=True, reduce_normal=True, workers=1, runs_dir=tmp_path / "runs",
                 cache_dir=pile_cache)
    assert result.rows and result.rows[0]["k"] == 1.0
    assert result.to_dict()["reduces"] == ["bond shear strength", "tan(friction)", "rolling friction",
                                           "bond normal strength"]
    for r in result.rows:
        with open_log(r["log"]) as log:
            assert log.t_end == pytest.approx(0.03)
            # the runs ran with the rolling resistance reduced too
            assert log.scenario["strength_reduction_rolling"] is True
            assert log.scenario["strength_reduction_normal"] is True
