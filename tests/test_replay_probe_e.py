"""Probe E in both readings (followed grains, fixed bin), its peaks and its return to rest."""

import numpy as np
import pytest

from replay.probe_e import REST_SPEED, REST_WINDOW, ProbeSeries, ProbeTracker, summary_fields
from sim.frame import Contacts, Frame, Particles

DT = 0.001


def _frame(k, x, y, vx, vy):
    n = len(x)
    p = Particles.from_arrays(id=np.arange(n), x=x, y=y, vx=vx, vy=vy, omega=np.zeros(n),
                              radius=np.full(n, 0.0015))
    c = Contacts.from_arrays(i=[], j=[], fn=[], fn_contact=[], fn_bond=[], ft=[], bonded=[])
    return Frame(k, k * DT, p, c)


def _sliding_crest(n_frames=300, t_slide=0.1, v_slide=-0.2, t_stop=0.2):
    """Grains 0-2 sit at E and slide down-right at v_slide m/s from t_slide to t_stop; grain
    3 sits 20 mm away and never moves; grain 4 enters E's bin from above at 0.25 s."""
    tracker = ProbeTracker((0.0, 0.0), 0.005)
    x = np.array([0.0, 0.002, -0.002, 0.02, 0.0])
    y = np.array([0.0, 0.001, -0.001, 0.0, 0.05])
    for k in range(n_frames):
        t = k * DT
        moving = t_slide <= t < t_stop
        vx = np.where(np.arange(5) < 3, -v_slide if moving else 0.0, 0.0)
        vy = np.where(np.arange(5) < 3, v_slide if moving else 0.0, 0.0)
        if t >= 0.25:
            x[4], y[4] = 0.0, 0.0
        tracker.update(_frame(k, x.copy(), y.copy(), vx, vy))
        x, y = x + vx * DT, y + vy * DT
    return tracker


def test_followed_grains_show_the_whole_slide_and_its_stop():
    s = _sliding_crest().series("followed")
    assert s.n.min() == 3 and s.n.max() == 3  # the same three grains throughout
    peak = s.down_peak
    assert peak.t == pytest.approx(0.1) and peak.vy == pytest.approx(-0.2)
    assert s.up_peak is None  # never moved up
    assert s.return_to_rest() == pytest.approx(0.2)


def test_bin_empties_as_the_crest_leaves_and_refills_with_other_grains():
    s = _sliding_crest().series("bin")
    # sliding at 0.28 m/s (diagonal), grains leave the 5 mm bin within ~20 ms of the start
    assert s.n[0] == 3
    empty = np.flatnonzero(s.n == 0)
    assert empty.size and 0.1 < s.t[empty[0]] < 0.13
    assert s.n[-1] == 1  # grain 4 sits in the bin at the end
    assert s.down_peak.t == pytest.approx(0.1)
    # the bin is at rest again as soon as the slid grains have left it, before the slide stops
    assert s.return_to_rest() < 0.13


def test_at_rest_needs_the_whole_window():
    t = np.arange(0, 0.1, DT)
    vy = np.where((t > 0.03) & (t < 0.035), -0.01, 0.0)  # a 5 ms blip
    s = ProbeSeries("followed", t, 0 * t, vy, np.ones_like(t, dtype=np.int64))
    assert s.at_rest_from(0.0) == 0.0  # quiet 0-0.03 s: longer than the window
    assert s.at_rest_from(0.02) == pytest.approx(0.035)  # 0.02-0.03 is too short before the blip
    slow = ProbeSeries("followed", t, 0 * t, np.full_like(t, -0.5 * REST_SPEED), np.ones_like(t, dtype=np.int64))
    assert slow.at_rest_from() == 0.0 and slow.return_to_rest() is None  # never moved
    fast = ProbeSeries("followed", t, 0 * t, np.full_like(t, -2 * REST_SPEED), np.ones_like(t, dtype=np.int64))
    assert fast.at_rest_from() is None and fast.return_to_rest() is None
    assert REST_WINDOW > 5 * DT


def test_summary_fields_give_both_peaks_and_the_alarm_against_the_downward_one():
    s = _sliding_crest().series("followed")
    f = summary_fields(s, alarm_time=0.095, plate_stop=0.15)
    assert f["e_followed_down_peak_time_s"] == pytest.approx(0.1)
    assert f["alarm_minus_e_followed_down_s"] == pytest.approx(-0.005)
    assert f["e_followed_up_peak_time_s"] is None and f["alarm_minus_e_followed_up_s"] is None
    assert f["e_followed_rest_after_plate_stop_s"] == pytest.approx(0.05)  # 0.2 s - 0.15 s
    none = summary_fields(s, alarm_time=None, plate_stop=0.15)
    assert none["alarm_minus_e_followed_down_s"] is None


def test_tracker_rejects_bad_input():
    with pytest.raises(ValueError, match="radius"):
        ProbeTracker((0.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="mode"):
        ProbeTracker((0.0, 0.0), 0.001).series("window")
