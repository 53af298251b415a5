import pytest

from replay.studies.validate import REST, checks_for_seed, position_scenarios, table_markdown, Validation
from sim.scenario import load_scenario


def _row(pos, alarm, peak, angle, seed=1):
    return {"position": pos, "seed": seed, "alarm_time_s": alarm, "e_peak_time_s": peak, "slip_angle_deg": angle}


def test_checks_pass_on_the_papers_own_numbers():
    rows = [_row("A", 0.200, 0.205, 63.0), _row("B", 0.300, 0.302, 40.0), _row("C", 0.600, 0.595, 31.0),
            _row("D", None, 0.8, None), _row(REST, None, 0.1, None)]
    checks = checks_for_seed(rows, 1, tolerance=0.01)
    assert len(checks) == 7 and all(c.passed for c in checks), [c.detail for c in checks if not c.passed]


def test_checks_say_which_failed_and_by_how_much():
    rows = [_row("A", 0.20, 0.25, 45.0), _row("B", 0.18, 0.30, 50.0), _row("C", None, 0.6, None),
            _row("D", 0.7, 0.8, 80.0), _row(REST, 0.5, 0.1, None)]
    failed = {c.name: c.detail for c in checks_for_seed(rows, 1, tolerance=0.01) if not c.passed}
    assert failed["A alarms near its E peak"].endswith("off by -0.0500 s (tolerance 0.01 s)")
    assert failed["C alarms near its E peak"] == "C: no alarm"
    assert "D neither alarms nor slips" in failed and "pile at rest does not alarm" in failed
    assert "alarm onsets ordered A < B < C" in failed and "slip angles ordered A > B > C" in failed
    md = table_markdown(Validation(rows=rows, checks=checks_for_seed(rows, 1, 0.01)))
    assert "FAILED" in md and "- [ ] seed 1: C alarms near its E peak -- C: no alarm" in md


def test_position_scenarios_cover_positions_seeds_and_a_quiet_run():
    base = load_scenario("quick")
    ss = position_scenarios(base, ["A", "-30", REST], seeds=[1, 2])
    assert [(s.seed, s.plate.position) for s in ss] == [(1, "A"), (1, None), (1, REST), (2, "A"), (2, None), (2, REST)]
    assert ss[1].plate.x == pytest.approx(-0.030)
    assert ss[2].plate.speed == 0.0


def test_positions_between_the_named_ones_are_held_to_the_same_claims():
    named = {"A": -52.5, "B": -62.5, "C": -72.5, "D": -82.5}
    rows = [_row("A", 0.20, 0.20, 63.0), _row("-57.5", 0.25, 0.30, 50.0), _row("B", 0.30, 0.30, 40.0),
            _row("C", 0.60, 0.60, 31.0), _row("-77.5", 0.7, 0.7, 20.0), _row("D", None, 0.8, None),
            _row("-90.0", 0.4, 0.8, None)]
    for r in rows:
        r["x_mm"] = named[r["position"]] if r["position"] in named else float(r["position"])
    checks = {c.name: c for c in checks_for_seed(rows, 1, tolerance=0.01, named_x_mm=named)}
    # -57.5 is between A and C: its alarm is 0.05 s off its E peak, in order by distance
    assert not checks["-57.5 alarms near its E peak"].passed
    assert checks["alarm onsets ordered A < -57.5 < B < C"].passed
    assert checks["slip angles ordered A > -57.5 > B > C"].passed
    # -90 is beyond D: held to D's claim; -77.5 (between C and D) has no claim
    assert not checks["-90.0 neither alarms nor slips"].passed and checks["D neither alarms nor slips"].passed
    assert not any("-77.5" in name for name in checks)
    # without the named positions only the named rows are checked, as before
    assert not any("-57.5" in c.name for c in checks_for_seed(rows, 1, tolerance=0.01))
