"""The Foxglove view: the stock mcap reader opens it; it holds the scene, metric and alarm channels."""

from __future__ import annotations

import json

import numpy as np
import pytest

from monitor.online import Monitor
from monitor.synthetic import write_crack_log
from sim.log import open_log
from sim.scenario import Scenario, load_scenario
from slopewatch.cli import main

pytest.importorskip("foxglove", reason="foxglove-sdk (the [view] extra) is not installed")
mcap_reader = pytest.importorskip("mcap.reader")

FRAMES, CRACK, EVERY = 36, 26, 5


@pytest.fixture(scope="module")
def crack_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("view") / "crack.mcap"
    write_crack_log(path, load_scenario("paper"), frames=FRAMES, crack_frame=CRACK)
    return path


def _messages(path):
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        channels = {ch.topic: (ch.message_encoding, summary.schemas[ch.schema_id].name)
                    for ch in summary.channels.values()}
        messages = [(ch.topic, schema, msg) for schema, ch, msg in reader.iter_messages()]
    return channels, messages


def test_view_holds_scene_metrics_and_alarm(runner, crack_log, tmp_path):
    out = tmp_path / "view.mcap"
    result = runner.invoke(main, ["log", "view", str(crack_log), "--out", str(out), "--every", str(EVERY)])
    assert result.exit_code == 0, result.output
    assert f"alarm at {CRACK * 1e-3:.4f} s" in result.stdout
    channels, messages = _messages(out)
    assert channels["/scene"] == ("protobuf", "foxglove.SceneUpdate")
    for topic in ("/metrics/I", "/metrics/II", "/metrics/V", "/alarm", "/alarm/event", "/probe_e"):
        assert channels[topic][0] == "json", topic
    by_topic: dict[str, list] = {}
    for topic, _schema, msg in messages:
        by_topic.setdefault(topic, []).append(msg)
    assert len(by_topic["/scene"]) == len(range(0, FRAMES, EVERY))

    # the metrics channel holds what the monitor computes, frame by frame
    with open_log(crack_log) as lf:
        records = list(lf.records())
        mon = Monitor(Scenario.from_dict(lf.scenario))
    want = [e.metrics.avg_shortest_path for r in records for e in mon.process(r)
            if getattr(e, "region", None) == "II" and e.type == "metrics"]
    got = [json.loads(m.data)["avg_shortest_path"] for m in by_topic["/metrics/II"]]
    assert got == pytest.approx(want)

    # the alarm: a 0/1 series that turns on at the detection frame, and one event
    active = [json.loads(m.data)["active"] for m in by_topic["/alarm"]]
    detected = mon.alarms[0].alarm.detected_index
    assert active == [0] * detected + [1] * (FRAMES - detected)
    event = json.loads(by_topic["/alarm/event"][0].data)
    assert len(by_topic["/alarm/event"]) == 1 and event["region"] == "II"
    assert event["onset_time_s"] == pytest.approx(CRACK * 1e-3)


def test_scene_decodes_with_its_own_schema(runner, crack_log, tmp_path):
    """The scene decoded with the protobuf schema the file carries: grains where the frame has them."""
    pytest.importorskip("google.protobuf", reason="protobuf is not installed")
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    out = tmp_path / "view.mcap"
    assert runner.invoke(main, ["log", "view", str(crack_log), "--out", str(out),
                                "--every", "30"]).exit_code == 0
    _, messages = _messages(out)
    scenes = [(schema, msg) for topic, schema, msg in messages if topic == "/scene"]
    schema = scenes[0][0]
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    with open_log(crack_log) as lf:
        frames = list(lf.frames())
    detected = _detected_index(crack_log)
    for (schema, msg), frame in zip(scenes, frames[::30]):
        entities = {e.id: e for e in cls.FromString(msg.data).entities}
        assert msg.log_time == round(frame.t * 1e9)
        grains = entities["grains"].spheres
        xy = np.array([[s.pose.position.x, s.pose.position.y] for s in grains])
        np.testing.assert_allclose(xy, np.column_stack((frame.particles.x, frame.particles.y)))
        np.testing.assert_allclose([s.size.x for s in grains], 2 * frame.particles.radius)
        assert len(entities["force_chains"].lines[0].points) == 2 * len(frame.contacts)
        assert {"plate", "probe_e"} <= set(entities)
        assert ("alarm" in entities) == (frame.index >= detected)


def _detected_index(path) -> int:
    with open_log(path) as lf:
        mon = Monitor(Scenario.from_dict(lf.scenario))
        for r in lf.records():
            mon.process(r)
    return mon.alarms[0].alarm.detected_index


def test_bad_colour_is_one_line(runner, crack_log, tmp_path):
    result = runner.invoke(main, ["log", "view", str(crack_log), "--out", str(tmp_path / "v.mcap"),
                                  "--colour", "heat"])
    assert result.exit_code == 2 and "heat" in result.output


def test_layout_names_channels_the_view_writes(runner, crack_log, tmp_path):
    from pathlib import Path

    layout = json.loads((Path(__file__).parents[1] / "docs" / "foxglove-layout.json").read_text())
    out = tmp_path / "view.mcap"
    assert runner.invoke(main, ["log", "view", str(crack_log), "--out", str(out), "--every", "10"]).exit_code == 0
    channels, messages = _messages(out)
    fields = {topic: set(json.loads(msg.data)) for topic, _s, msg in messages if channels[topic][0] == "json"}
    for panel, config in layout["configById"].items():
        for path in config.get("paths", []):
            topic, _, field = path["value"].partition(".")
            assert field in fields[topic], (panel, path["value"])
        for topic in config.get("topics", {}):
            assert topic in channels, (panel, topic)
        if "topicPath" in config:
            assert config["topicPath"] in channels, panel
