"""Validation on real runs: the quick scenario in the default suite, the paper one marked slow."""

import pytest

from replay.studies.validate import REST, validate, write_report


def test_quick_validation_alarms_near_the_crest_and_stays_quiet_at_rest(tmp_path, pile_cache, quick_pile):
    # A, nearest the crest, and x = -45 mm, the farthest a 10 mm plate fits in quick's box
    v = validate("quick", positions=["A", "-45"], seeds=[1], workers=1, runs_dir=tmp_path / "runs",
                 cache_dir=pile_cache)
    rows = {r["position"]: r for r in v.rows}
    assert rows["A"]["error"] is None and rows["A"]["alarm_time_s"] is not None
    assert rows[REST]["alarm_time_s"] is None
    # the slope slid, and the alarm marks the crack running through to the face (the
    # validation's finding, docs/validation.md), not the later E peak
    assert rows["A"]["slip_angle_deg"] is not None
    assert abs(rows["A"]["alarm_minus_crack_s"]) <= 0.010 < -rows["A"]["alarm_minus_peak_s"]
    # far from the crest the plate breaks bonds under itself, no crack reaches the face: no alarm
    far = rows["-45.0"]
    assert far["error"] is None and far["bonds_broken"] > 0
    assert far["slip_angle_deg"] is None and far["alarm_time_s"] is None
    names = {c.name for c in v.checks}
    assert "pile at rest does not alarm" in names and "A alarms near its E peak" in names
    files = write_report(v, tmp_path / "report")
    assert (tmp_path / "report" / "validation.md").exists() and len(files) > 10


@pytest.mark.slow
def test_paper_validation_three_seeds(tmp_path_factory):
    """The full paper validation: A-D and a rest run for three packing seeds (long: see
    docs/validation.md for its cost). Records the table; asserts only that every run finished,
    since whether the paper's claims hold is the result being measured, not a precondition."""
    out = tmp_path_factory.mktemp("paper-validation")
    v = validate("paper", seeds=[1, 2, 3], workers=2, runs_dir=out / "runs")
    write_report(v, out / "report")
    assert all(r["error"] is None for r in v.rows), [r["error"] for r in v.rows if r["error"]]
