import json

import pytest

from monitor.online import Monitor, run
from monitor.sinks import JsonLinesSink
from monitor.synthetic import crack_run
from replay.session import replay_log
from sim.frame import Frame, RunEnd
from sim.log import LogWriter
from sim.scenario import load_scenario


@pytest.fixture(scope="module")
def crack_log(tmp_path_factory):
    s = load_scenario("paper")
    path = tmp_path_factory.mktemp("replay") / "crack.mcap"
    records = list(crack_run(s, frames=100, crack_frame=60))
    with LogWriter(path, s.to_dict(), "test") as w:
        for r in records:
            if isinstance(r, RunEnd):
                w.finish(r)
            else:
                w.write_record(r)
    return s, path, records


def test_replay_equals_the_monitor_on_the_same_records(crack_log, tmp_path):
    import io

    s, path, records = crack_log
    direct = io.StringIO()
    run(records, Monitor(s), [JsonLinesSink(direct)])
    replayed = io.StringIO()
    result = replay_log(path, sinks=[JsonLinesSink(replayed)])
    assert replayed.getvalue() == direct.getvalue()  # to the last digit
    assert result.summary.alarm_time_s == pytest.approx(0.06)
    assert result.summary.frames == 100
    assert result.metrics.num_rows == 100 * 5


def test_replay_json_summary_keys_and_values(crack_log):
    _, path, _ = crack_log
    out = replay_log(path, snapshot_times=[0.05]).to_dict()
    for key in ("alarm_time_s", "e_peak_time_s", "e_peak_vy_m_s", "alarm_minus_peak_s", "slip_angle_deg",
                "bonds_broken", "frames", "lead_time_s"):
        assert key in out
    json.dumps(out)
    assert out["alarm_minus_peak_s"] == pytest.approx(out["alarm_time_s"] - out["e_peak_time_s"])


def test_replay_of_a_cut_log_stops_at_the_last_complete_frame(crack_log, tmp_path):
    _, path, _ = crack_log
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(UserWarning):
        result = replay_log(cut)
    assert 0 < result.summary.frames < 100
    assert isinstance(result.last_frame, Frame)


def test_paced_replay_takes_simulated_time_over_speed(crack_log):
    import time

    _, path, _ = crack_log
    start = time.perf_counter()
    replay_log(path, speed=10.0)  # 0.099 s simulated -> >= ~0.0099 s
    assert time.perf_counter() - start >= 0.099 / 10.0


def test_the_plate_peak_force_is_the_largest_force_the_log_carries(tmp_path):
    from sim.frame import PlateSample

    s = load_scenario("paper")
    records = list(crack_run(s, frames=20, crack_frame=12))
    forces = [0.0, 0.4, 1.7, 3.2, 3.2, 0.9, 0.0]  # a tie at the peak: the earlier one counts
    path = tmp_path / "plate.mcap"
    with LogWriter(path, s.to_dict(), "test") as w:
        for r in records:
            if isinstance(r, RunEnd):
                w.finish(r)
                continue
            w.write_record(r)
            if isinstance(r, Frame) and r.index < len(forces):
                w.write_record(PlateSample(t=r.t, x=s.plate.x, y=0.05, fx=0.0, fy=forces[r.index]))
    out = replay_log(path).to_dict()
    frames = [r for r in records if isinstance(r, Frame)]
    assert out["plate_peak_force_n"] == 3.2 and out["plate_peak_force_time_s"] == frames[3].t
    # a log without plate samples has no peak force
    plain = tmp_path / "none.mcap"
    with LogWriter(plain, s.to_dict(), "test") as w:
        for r in records:
            w.finish(r) if isinstance(r, RunEnd) else w.write_record(r)
    assert replay_log(plain).to_dict()["plate_peak_force_n"] is None
