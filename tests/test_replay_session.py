import json

import pytest

from monitor.online import JsonLinesSink, Monitor, run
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
