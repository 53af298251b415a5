import numpy as np
import pytest

from sim.frame import BondBreak, BondCount, Frame, PlateSample, ProbeSample, RunEnd
from sim.run import aligned_dt, plate_start_y, probe_members, run_scenario
from sim.scenario import load_scenario


def read_records(path):
    from sim.log import open_log

    with open_log(path) as log:
        return list(log.records())


def short_quick(**overrides):
    return load_scenario("quick").with_overrides(**{"duration": 0.02, "frame_interval": 0.005, **overrides})


# --- pure parts ------------------------------------------------------------------------------------


def test_aligned_dt_divides_the_frame_interval():
    for dt, fi in [(2.1e-6, 1e-3), (1e-6, 1e-3), (3.7e-7, 5e-3), (1.0, 1e-3)]:
        step, n = aligned_dt(dt, fi)
        assert step <= dt and n * step == pytest.approx(fi, rel=1e-12)
        assert n == 1 or fi / (n - 1) > dt  # the largest such step


def test_plate_starts_gap_above_the_highest_grain_under_it():
    s = load_scenario("quick")
    x0, half, r = s.plate.x, s.plate.width / 2, 0.0015
    # one grain just outside the span (its rim reaches in by 0.5 mm), one under it, one far away higher
    x = np.array([x0 + half + 0.001, x0, x0 + 0.05])
    y = np.array([0.0105, 0.010, 0.030])
    rim = 0.0105 + np.sqrt(r**2 - 0.001**2)
    expected = max(rim, 0.010 + r) + s.plate.start_gap
    assert plate_start_y(s, x, y, np.full(3, r)) == pytest.approx(expected)
    with pytest.raises(ValueError, match="no grain under the plate"):
        plate_start_y(s, x[2:], y[2:], np.full(1, r))


def test_probe_members_are_the_grains_near_e():
    s = load_scenario("quick")
    ex, ey = s.probe_e_xy
    x = np.array([ex, ex + s.probe_e.radius * 0.99, ex + s.probe_e.radius * 1.01])
    assert probe_members(s, x, np.full(3, ey)).tolist() == [0, 1]
    with pytest.raises(ValueError, match="probe_e.radius_mm"):
        probe_members(s, x[2:], np.full(1, ey))


# --- with the engine and the log -------------------------------------------------------------------


def test_quick_pile_is_at_rest_and_stays_put(quick_pile):
    """Without the plate, the settled bonded pile's kinetic energy decays and nothing drifts."""
    s = load_scenario("quick")
    assert quick_pile.facts["at_rest"]
    assert 200 <= quick_pile.n_particles <= 600
    engine = quick_pile.engine(s)
    p0 = engine.particles()
    ke = [engine.kinetic_energy()]
    for _ in range(5):
        engine.advance(int(round(0.004 / engine.dt)))
        ke.append(engine.kinetic_energy())
    p1 = engine.particles()
    drift = np.hypot(p1.x - p0.x, p1.y - p0.y)
    weight = (4 / 3 * np.pi * p0.radius**3 * s.material.density * s.run.gravity).sum()
    # rest: kinetic energy far below the work of the pile's weight over one micrometre
    assert max(ke[1:]) < 1e-6 * weight
    assert drift.max() < 2e-6  # m, over 20 ms
    assert engine.bond_tally()[1:] == (0, 0)


def test_run_writes_a_complete_readable_log(quick_pile, tmp_path):
    s = short_quick()
    out = tmp_path / "run.mcap"
    result = run_scenario(s, out, pile=quick_pile)
    records = read_records(out)
    frames = [r for r in records if isinstance(r, Frame)]
    n = round(s.run.duration / s.run.frame_interval) + 1
    assert result.status == "finished" and result.frames == n
    assert [f.index for f in frames] == list(range(n))
    assert [f.t for f in frames] == pytest.approx([i * s.run.frame_interval for i in range(n)])
    assert all(len(f.particles) == quick_pile.n_particles for f in frames)
    for kind in (ProbeSample, PlateSample, BondCount):
        assert sum(isinstance(r, kind) for r in records) == n
    probes = [r for r in records if isinstance(r, ProbeSample)]
    assert all(p.n == result.probe_grains > 0 for p in probes)
    plates = [r for r in records if isinstance(r, PlateSample)]
    # the plate moves down at its speed
    assert plates[-1].y - plates[0].y == pytest.approx(-s.plate.speed * s.run.duration, rel=1e-6)
    breaks = [r for r in records if isinstance(r, BondBreak)]
    counts = [r for r in records if isinstance(r, BondCount)]
    assert counts[-1].broken_tension + counts[-1].broken_shear == len(breaks)
    assert isinstance(records[-1], RunEnd) and records[-1].status == "finished"
    assert records[-1].frames == n


def test_run_is_deterministic(quick_pile, tmp_path):
    s = short_quick()
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    run_scenario(s, a, pile=quick_pile, code_version="test")
    run_scenario(s, b, pile=quick_pile, code_version="test")
    assert a.read_bytes() == b.read_bytes()


def test_blow_up_ends_the_log_with_an_error(quick_pile, tmp_path):
    from sim.engine import BlowUpError

    s = short_quick(dt=1e-4)  # ~50x the Hertz limit
    out = tmp_path / "bad.mcap"
    with pytest.raises(BlowUpError) as info:
        run_scenario(s, out, pile=quick_pile)
    assert "smaller time step" in str(info.value)
    records = read_records(out)
    assert isinstance(records[0], Frame) and isinstance(records[-1], RunEnd)
    assert records[-1].status == "error" and "blew up" in records[-1].message


def test_probe_channel_follows_the_scenario_mode(quick_pile, tmp_path):
    """/probe_e carries the followed grains or the fixed bin as the scenario says, and replay's
    recomputation from the frames gives the same numbers for both readings."""
    from dataclasses import replace

    from replay.session import replay_log

    base = short_quick(duration=0.03, frame_interval=0.005)
    for mode in ("followed", "bin"):
        s = replace(base, probe_e=replace(base.probe_e, mode=mode))
        out = tmp_path / f"{mode}.mcap"
        run_scenario(s, out, pile=quick_pile)
        probe = [r for r in read_records(out) if isinstance(r, ProbeSample)]
        series = replay_log(out).probe_series[mode]
        # the simulator averages float64 velocities, replay the float32 ones a version-2 log stores
        assert np.allclose([p.vy for p in probe], series.vy, rtol=1e-6, atol=1e-9)
        assert [p.n for p in probe] == list(series.n)


def test_a_compliant_frame_drives_the_plate_through_its_spring(quick_pile, tmp_path):
    """On a compliant frame the log's plate samples are the plate's own motion: while it is
    free it follows the crosshead, and once it presses on the pile the force it logs is what
    the frame spring holds, k (y_plate - y_crosshead)."""
    from dataclasses import replace

    base = short_quick(duration=0.08, frame_interval=0.002)
    k = 2000.0
    s = replace(base, plate=replace(base.plate, frame_stiffness=k, speed=0.01))
    out = tmp_path / "framed.mcap"
    run_scenario(s, out, pile=quick_pile)
    plates = [r for r in read_records(out) if isinstance(r, PlateSample)]
    y0 = plates[0].y
    loaded = [p for p in plates if p.fy > 0.05]
    assert len(loaded) >= 5, "the plate hardly pressed on the pile"
    for p in loaded:
        crosshead = y0 - s.plate.speed * min(p.t, s.plate.load_duration)
        assert p.y > crosshead  # held up by the pile: the spring is pressed
        # spring force = soil force, up to the plate's M a and the dashpot's c (v - v_c) < 0.05 N here
        assert p.fy == pytest.approx(k * (p.y - crosshead), abs=0.05 + 0.05 * p.fy)
