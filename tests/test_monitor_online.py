"""The online loop on synthetic record streams, its sinks, and live == offline."""

import io
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from monitor.detectors import JumpDetector
from monitor.metrics import networkx_metrics
from monitor.network import make_edge_rule
from monitor.events import AlarmEvent, MetricsEvent
from monitor.online import LagMeter, Monitor, MonitorError, run
from monitor.sinks import JsonLinesSink, McapSink, ParquetSink, TextSink
from monitor.synthetic import crack_run, hex_pile_frame, write_crack_log
from sim.frame import Frame, ProbeSample, RunEnd
from sim.scenario import load_scenario
from sim.log import open_records

FRAMES, CRACK = 40, 28


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("paper")


@pytest.fixture(scope="module")
def records(scenario):
    return list(crack_run(scenario, frames=FRAMES, crack_frame=CRACK, seed=2))


@pytest.fixture(scope="module")
def log_path(tmp_path_factory, scenario):
    path = tmp_path_factory.mktemp("logs") / "crack.mcap"
    write_crack_log(path, scenario, frames=FRAMES, crack_frame=CRACK, seed=2)
    return path


def all_events(mon, records):
    return [e for r in records for e in mon.process(r)]


def test_crack_raises_one_alarm_at_its_onset(scenario, records):
    mon = Monitor(scenario)
    events = all_events(mon, records)
    alarms = [e for e in events if isinstance(e, AlarmEvent)]
    assert len(alarms) == 1
    a = alarms[0]
    assert (a.region, a.metric, a.alarm.onset_index, a.alarm.direction) == ("II", "avg_shortest_path", CRACK, "increase")
    s = mon.summary()
    assert s.frames == FRAMES and s.status == "finished"
    assert s.alarm_time_s == pytest.approx(CRACK * 1e-3)
    assert s.alarm_detected_time_s == pytest.approx((CRACK + 2) * 1e-3)
    assert s.e_peak_time_s == pytest.approx((CRACK + 5) * 1e-3) and s.e_peak_vy_m_s == -0.05
    assert s.alarm_minus_peak_s == pytest.approx(-5e-3)
    # one metrics event per region per frame: the watched region first, then the alarm, then
    # the others in layout order
    metrics = [e for e in events if isinstance(e, MetricsEvent)]
    assert len(metrics) == 5 * FRAMES
    assert [e.region for e in metrics[:5]] == ["II", "I", "III", "IV", "V"]
    k = events.index(a)
    assert events[k - 1].region == "II" and events[k + 1].region == "I"
    assert events[k - 1].frame == a.alarm.detected_index


def test_no_alarm_without_the_crack(scenario):
    recs = crack_run(scenario, frames=FRAMES, crack_frame=10**6, seed=4, n_particles=700, contacts=1500)
    mon = Monitor(scenario)
    assert not [e for e in all_events(mon, recs) if isinstance(e, AlarmEvent)]
    assert mon.summary().alarm_time_s is None


def assert_regions_match_networkx(metrics_by_region, names, masks, edges):
    """Each region's metrics equal a networkx recomputation of its induced subgraph."""
    for name, mask in zip(names, masks):
        members = np.flatnonzero(mask)
        local = np.full(len(mask), -1)
        local[members] = np.arange(len(members))
        sel = mask[edges[:, 0]] & mask[edges[:, 1]]
        ref = networkx_metrics(len(members), np.column_stack((local[edges[sel, 0]], local[edges[sel, 1]])))
        for k, v in ref.to_dict().items():
            assert getattr(metrics_by_region[name], k) == pytest.approx(v, rel=1e-10, nan_ok=True), (name, k)


def test_frame_metrics_equal_networkx(scenario):
    frame = hex_pile_frame(scenario, n_particles=500, contacts=1050, seed=5)
    mon = Monitor(scenario, edge_rule="all")
    events = mon.process(frame)
    masks = mon.layout.masks(frame.particles.x, frame.particles.y)
    assert_regions_match_networkx({e.region: e.metrics for e in events}, mon.layout.names, masks,
                                  mon.edge_rule.edges(frame.contacts))


def test_unchanged_regions_keep_their_values(scenario):
    f = hex_pile_frame(scenario, n_particles=400, contacts=900, seed=1)
    mon = Monitor(scenario, edge_rule="all")
    first = mon.process(f)
    again = mon.process(Frame(1, 0.001, f.particles, f.contacts))
    assert all(e.recomputed for e in first) and not any(e.recomputed for e in again)
    assert [e.metrics for e in first] == [e.metrics for e in again]
    # drop one contact inside region V only: V is recomputed, the others are not
    v = mon.layout.masks(f.particles.x, f.particles.y)[4]
    k = int(np.flatnonzero(v[f.contacts.i] & v[f.contacts.j])[0])
    keep = np.arange(len(f.contacts)) != k
    c = type(f.contacts).from_arrays(**{n: getattr(f.contacts, n)[keep] for n in
                                        ("i", "j", "fn", "fn_contact", "fn_bond", "ft", "bonded")})
    third = mon.process(Frame(2, 0.002, f.particles, c))
    assert [(e.region, e.recomputed) for e in third] == [
        ("II", False), ("I", False), ("III", False), ("IV", False), ("V", True)]


def test_frames_must_not_repeat(scenario):
    f = hex_pile_frame(scenario, n_particles=200, contacts=400)
    mon = Monitor(scenario)
    mon.process(f)
    with pytest.raises(MonitorError, match="must not repeat"):
        mon.process(f)


def test_settings_are_checked(scenario):
    with pytest.raises(MonitorError):
        Monitor(scenario, watch=[("VI", "avg_shortest_path")])
    with pytest.raises(MonitorError):
        Monitor(scenario, watch=[("II", "diameter")])
    with pytest.raises(ValueError):
        Monitor(scenario, edge_rule="nope")


def test_other_metrics_can_be_watched(scenario, records):
    """Each watched (region, metric) gets its own detector: the largest component's average
    shortest path jumps with the crack as the whole region's does, the component count does
    not change at the crack; the summary's alarm is the first watched series."""
    watch = [("II", "avg_shortest_path"), ("II", "largest_component_avg_shortest_path"), ("II", "efficiency")]
    mon = Monitor(scenario, watch=watch)
    alarms = {a.metric: a.alarm for a in all_events(mon, records) if isinstance(a, AlarmEvent)}
    assert set(alarms) == {"avg_shortest_path", "largest_component_avg_shortest_path"}
    assert all(a.onset_index == CRACK and a.direction == "increase" for a in alarms.values())
    assert set(mon.detectors) == set(watch)
    s = mon.summary()
    assert s.alarm_metric == "avg_shortest_path" and s.alarm_time_s == pytest.approx(CRACK * 1e-3)


def test_current_membership_follows_the_grains(scenario, records):
    """With membership "current" a grain counts in the region it is in now; with "initial" in
    the one it started in. Moving every grain 30 mm to the right moves grains across region
    borders: the node counts follow the new positions (counted here with Region.contains)."""
    first = records[0]
    p = first.particles
    moved_p = type(p).from_arrays(id=p.id, x=p.x + 0.03, y=p.y, vx=p.vx, vy=p.vy, omega=p.omega,
                                  radius=p.radius)
    moved = Frame(1, first.t + 0.001, moved_p, first.contacts)
    nodes = {}
    for mode in ("initial", "current"):
        mon = Monitor(scenario, membership=mode)
        events = [e for f in (first, moved) for e in mon.process(f) if isinstance(e, MetricsEvent)]
        nodes[mode] = {(e.frame, e.region): e.metrics.nodes for e in events}
    layout = Monitor(scenario).layout
    for region in layout.regions:
        before = int(region.contains(p.x, p.y).sum())
        after = int(region.contains(moved_p.x, moved_p.y).sum())
        assert nodes["initial"][(0, region.name)] == nodes["current"][(0, region.name)] == before
        assert nodes["initial"][(1, region.name)] == before
        assert nodes["current"][(1, region.name)] == after
    assert any(nodes["current"][(1, r)] != nodes["initial"][(1, r)] for r in layout.names)


def test_sinks(scenario, records, tmp_path):
    text, lines = io.StringIO(), io.StringIO()
    parquet = tmp_path / "m.parquet"
    mcap = tmp_path / "m.mcap"
    summary = run(records, Monitor(scenario),
                  [TextSink(text), JsonLinesSink(lines), ParquetSink(parquet), McapSink(mcap)])
    out = text.getvalue()
    assert "ALARM" in out and "region II" in out and "delay 2.0 ms" in out and "summary:" in out
    parsed = [json.loads(s) for s in lines.getvalue().splitlines()]
    assert {p["type"] for p in parsed} == {"metrics", "alarm", "summary"}
    assert parsed[-1]["type"] == "summary" and parsed[-1]["alarm_time_s"] == summary.alarm_time_s
    alarm = next(p for p in parsed if p["type"] == "alarm")
    assert set(alarm) >= {"onset_time_s", "detected_time_s", "region", "metric", "before", "after"}
    assert set(parsed[0]) >= {"t", "region", "avg_degree", "clustering", "avg_shortest_path", "nodes",
                              "edges", "components", "efficiency"}
    import pyarrow.parquet as pq
    table = pq.read_table(parquet)
    assert table.num_rows == 5 * FRAMES
    meta = json.loads(table.schema.metadata[b"slopewatch.monitor"])
    assert meta["alarms"][0]["onset_time_s"] == summary.alarm_time_s
    rows = table.to_pydict()
    ii = [v for v, r in zip(rows["avg_shortest_path"], rows["region"]) if r == "II"]
    assert ii == [p["avg_shortest_path"] for p in parsed
                                       if p["type"] == "metrics" and p["region"] == "II"]
    raw = mcap.read_bytes()
    assert raw.startswith(b"\x89MCAP0\r\n") and b"/monitor/metrics/II" in raw and b"/monitor/alarm" in raw


def test_json_nan_becomes_null(scenario):
    # a frame with no contacts: path lengths are NaN
    f = hex_pile_frame(scenario, n_particles=50, contacts=0)
    buf = io.StringIO()
    run([f], Monitor(scenario), [JsonLinesSink(buf)])
    first = json.loads(buf.getvalue().splitlines()[0])
    assert first["avg_shortest_path"] is None and first["edges"] == 0


def test_run_closes_sinks_when_a_record_is_bad(scenario):
    closed = []

    class Probe:
        def write(self, event):
            pass

        def close(self):
            closed.append(True)

    f = hex_pile_frame(scenario, n_particles=50, contacts=60)
    with pytest.raises(MonitorError):
        run([f, f], Monitor(scenario), [Probe()])
    assert closed == [True]


def test_e_peak_is_the_most_negative_vy(scenario):
    mon = Monitor(scenario)
    for t, vy in [(0.1, -0.01), (0.2, -0.03), (0.3, 0.05), (0.4, -0.03)]:
        mon.process(ProbeSample(t=t, vx=0.0, vy=vy, n=3))
    mon.process(RunEnd(t=0.4, frames=0, status="error", message="x"))
    s = mon.summary()
    assert (s.e_peak_time_s, s.e_peak_vy_m_s, s.status, s.alarm_time_s) == (0.2, -0.03, "error", None)


def test_lag_meter_reports_falling_behind_once():
    clock = [0.0]
    meter = LagMeter(tolerance=0.25, clock=lambda: clock[0])

    def frame(k):
        return Frame(k, k * 0.01, None, None)

    # frames 0-9 arrive after waiting (anchors), written 0.1 s apart: pace 0.1 sim-s per s
    for k in range(10):
        clock[0] = k * 0.1
        meter.arrived(frame(k), 0.05 + 0.01 * (k % 3), clock[0])  # waits vary
        assert meter.processed(frame(k), 0.01) is None
    # from frame 10 on the monitor takes 0.2 s per frame and never waits
    events = []
    for k in range(10, 20):
        clock[0] += 0.2
        meter.arrived(frame(k), 0.0, clock[0])
        e = meter.processed(frame(k), 0.01)
        events += [e] if e else []
    assert len(events) == 1
    lag = events[0]
    # frame k was written at 0.9 + (k - 9) * 0.1; processed at 0.9 + (k - 9) * 0.2
    k = lag.frame
    assert lag.seconds == pytest.approx((k - 9) * 0.1) and lag.seconds > 0.25
    assert lag.frames == round(lag.seconds / 0.1)


def events_json(lines):
    return [json.loads(s) for s in lines.splitlines() if json.loads(s)["type"] != "lag"]


def test_offline_file_stream_and_live_follow_are_identical(scenario, log_path, tmp_path):
    def monitored(reader, scen):
        buf = io.StringIO()
        with reader:
            run(reader, Monitor(scen), [JsonLinesSink(buf)])
        return events_json(buf.getvalue())

    offline = monitored(*open_records(str(log_path)))
    assert offline == monitored(*open_records("-", stdin=io.BytesIO(log_path.read_bytes())))
    # live: a writer in another process, paced, while we follow the growing file
    live_path = tmp_path / "live.mcap"
    writer = subprocess.Popen([sys.executable, "-m", "monitor.synthetic", str(live_path), "0.005",
                               str(FRAMES), str(CRACK)], stderr=subprocess.DEVNULL)
    try:
        reader, scen = open_records(live_path, follow=True, wait_timeout=30)
        buf = io.StringIO()
        with reader:
            run(reader, Monitor(scen), [JsonLinesSink(buf)], lag=LagMeter())
    finally:
        assert writer.wait(timeout=60) == 0
    live = events_json(buf.getvalue())
    # the same records as the offline log (the module fixture uses seed 2; the writer seed 0)
    ref = monitored(*open_records(str(live_path)))
    assert live == ref
    assert live[-1]["frames"] == FRAMES and live[-1]["alarm_time_s"] == pytest.approx(CRACK * 1e-3)
    assert not math.isnan(live[0]["avg_degree"])


def test_monitoring_a_log_never_imports_the_engine(log_path):
    # the monitor's own numba kernels (monitor.kernels) yes, the simulator's DEM no
    code = ("import sys; from monitor.online import Monitor, run; from sim.log import open_records; "
            "import itertools; "
            f"records, s = open_records({str(log_path)!r}); run(itertools.islice(records, 8), Monitor(s)); "
            "print(sorted(m for m in sys.modules if m.startswith(('sim.kernels.', 'sim.engine')) "
            "and m not in ('sim.kernels.layer', 'sim.kernels.sort')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.slow
def test_quick_run_between_a_and_b_alarms_between_first_breaks_and_e_peak(tmp_path, quick_pile, pile_cache):
    """A real quick run at x = -27.5 mm (between quick's A and B, not a validation position):
    the alarm fires after the first bond breaks and before the E velocity peak (a lead time;
    the exact gap moves with the engine version: 10-30 ms seen), and a real frame's metrics
    equal networkx's."""
    from sim.frame import BondBreak
    from sim.log import open_log
    from sim.run import run_scenario

    from sim.scenario import Scenario

    s = load_scenario("quick").with_overrides(plate_x=-0.0275)
    path = tmp_path / "q.mcap"
    run_scenario(s, path, pile=quick_pile, cache_dir=pile_cache)
    log = open_log(path)
    records = list(log.records())
    scenario = Scenario.from_dict(log.scenario)
    mon = Monitor(scenario)
    for r in records:
        mon.process(r)
    summary = mon.summary()
    # the metrics of a real (late, cracked) frame equal networkx's
    frame = [r for r in records if isinstance(r, Frame)][-1]
    check = Monitor(scenario, edge_rule="all")
    events = check.process(frame)
    masks = check.membership.masks(frame.particles.id, frame.particles.x, frame.particles.y)
    assert_regions_match_networkx({e.region: e.metrics for e in events if isinstance(e, MetricsEvent)},
                                  check.layout.names, masks, make_edge_rule("all").edges(frame.contacts))
    breaks = sorted(r.t for r in records if isinstance(r, BondBreak))
    assert summary.alarm_time_s is not None
    assert breaks and breaks[0] - s.run.frame_interval <= summary.alarm_time_s < summary.e_peak_time_s


def test_live_collector_keeps_gc_off_the_frame_path_and_restores_it():
    import gc

    from monitor.online import LiveCollector

    assert gc.isenabled()
    c = LiveCollector()  # objects so far frozen, automatic collection off
    assert not gc.isenabled() and gc.get_freeze_count() > 0
    for _ in range(LiveCollector.MIDDLE_EVERY):
        junk = []
        junk.append(junk)  # a reference cycle
        del junk
        c.frame_done()  # young generation collected after each frame
    assert gc.get_count()[0] < 700
    c.close()
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_live_run_gives_the_same_events_and_restores_gc(log_path):
    """With ``lag`` (live) run() keeps the collector off the frame path: the same
    events, and the collector is back as it was afterwards."""
    import gc

    def monitored(lag):
        reader, scen = open_records(str(log_path))
        buf = io.StringIO()
        with reader:
            run(reader, Monitor(scen), [JsonLinesSink(buf)], lag=lag)
        return events_json(buf.getvalue())

    assert monitored(LagMeter()) == monitored(None)
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_the_live_warm_up_says_nothing():
    """prepare_live runs the frame path on a stand-in pile that leaves regions empty: no
    RegionWarning (or anything else) may reach the user before the run has started."""
    import warnings

    from monitor.online import prepare_live

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        prepare_live(load_scenario("paper"))
    assert [str(w.message) for w in caught] == []
