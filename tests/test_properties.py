"""Property-based tests (Hypothesis) for issue 11: scenario values, region polygons, CLI numbers,
and log bytes with cuts, flips and appended garbage.

The properties: only the documented error types escape (ScenarioError, RegionError,
LogFormatError, one-line click errors); a shorter cut never yields more frames, and what it
yields is a prefix of the full log; a damaged log never yields a frame that differs from the
one written; inputs are never modified; nothing is written outside the output folder.

Examples are bounded and derandomized so the default suite stays quick and deterministic.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from monitor.regions import Region, RegionError, polygon_area, self_intersection
from sim.frame import Frame
from sim.log import LogFormatError, LogWarning, open_log, read_stream, recover_log
from sim.scenario import Scenario, ScenarioError, load_scenario, scenario_from_toml, scenario_toml

from .log_samples import as_v2, make_records, write_log

SETTINGS = dict(deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                      HealthCheck.too_slow])

# --- scenario values -----------------------------------------------------------------------

BASE_TOML, _ = scenario_toml("quick")
NUMERIC_KEYS = [(sec, key) for sec, table in BASE_TOML.items() if isinstance(table, dict)
                for key, v in table.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
WILD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**30, max_value=10**30),
    st.sampled_from([0, -0.0, 1e-300, 1e300, -1, 1e9]),
    st.text(max_size=5), st.booleans(), st.none(), st.lists(st.integers(), max_size=2),
)


def _finite_numbers(s: Scenario) -> bool:
    from sim.scenario import _numbers

    return all(math.isfinite(v) for _, v in _numbers(s))


@settings(max_examples=300, **SETTINGS)
@given(changes=st.lists(st.tuples(st.sampled_from(NUMERIC_KEYS), WILD), min_size=1, max_size=4),
       name=st.one_of(st.just("quick"), st.text(max_size=12)))
def test_scenario_values_give_a_valid_scenario_or_a_scenario_error(changes, name):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE_TOML.items()}
    data["name"] = name
    for (sec, key), value in changes:
        if value is None:
            data[sec].pop(key, None)
        else:
            data[sec][key] = value
    try:
        s = scenario_from_toml(data, "fuzz.toml")
    except ScenarioError as exc:
        assert str(exc).startswith("fuzz.toml: ") and "\n" not in str(exc)
        return
    assert _finite_numbers(s)
    assert "/" not in s.name and not s.name.startswith(".")
    assert Scenario.from_dict(s.to_dict(), "round trip") == s  # what a log stores reads back


@settings(max_examples=200, **SETTINGS)
@given(path=st.lists(st.sampled_from(["box", "pile", "plate", "run", "material", "bond", "name", "seed",
                                      "width", "x", "speed", "duration", "positions", "A"]),
                     min_size=1, max_size=3),
       value=WILD)
def test_a_mutated_log_scenario_is_valid_or_a_scenario_error(path, value):
    data = load_scenario("quick").to_dict()
    node = data
    for key in path[:-1]:
        node = node.get(key) if isinstance(node, dict) else None
    if isinstance(node, dict):
        node[path[-1]] = value
    try:
        s = Scenario.from_dict(data, "log")
    except ScenarioError as exc:
        assert str(exc).startswith("log: ") and "\n" not in str(exc)
        return
    assert _finite_numbers(s) and s.box.width > 0 and s.run.frame_interval > 0


# --- region polygons ---------------------------------------------------------------------------

COORD = st.one_of(st.integers(-60, 60).map(float), st.floats(-0.1, 0.1), st.sampled_from([0.0, 1e-12, 50.0]))


@settings(max_examples=400, **SETTINGS)
@given(vertices=st.lists(st.tuples(COORD, COORD), min_size=0, max_size=8), shift=st.integers(0, 7))
def test_region_polygons_are_simple_with_area_or_refused(vertices, shift):
    def accepted(v):
        try:
            Region("R", np.array(v, dtype=np.float64).reshape(-1, 2))
        except RegionError as exc:
            assert "\n" not in str(exc)
            return False
        return True

    ok = accepted(vertices)
    if ok:
        poly = np.array(vertices)
        assert abs(polygon_area(poly)) > 0 and self_intersection(poly) is None
        region = Region("R", poly)
        # the centroid of a triangle fan is not always inside; but every vertex-free point far
        # outside the bounding box is outside
        far = poly.max(axis=0) + 1.0
        assert not region.contains([far[0]], [far[1]])[0]
    if len(vertices) >= 3:
        # the outline, not its numbering: reversed or started elsewhere, the verdict is the same
        k = shift % len(vertices)
        assert accepted(vertices[::-1]) == ok
        assert accepted(vertices[k:] + vertices[:k]) == ok


def test_self_intersection_against_brute_force_on_a_known_star():
    # a pentagram drawn point to point crosses itself; the pentagon through the same points does not
    angles = np.radians(90 + 72 * np.arange(5))
    pts = np.column_stack([np.cos(angles), np.sin(angles)])
    assert self_intersection(pts) is None
    assert self_intersection(pts[[0, 2, 4, 1, 3]]) is not None


# --- CLI numbers -------------------------------------------------------------------------------

NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e300", "1e-300", "-0", "0", "1e-9", "abc", ""]),
    st.integers(-10**20, 10**20).map(str),
)


class _Reached(ValueError):
    """Stands in for the physics: the CLI accepted the numbers and called the run."""


@settings(max_examples=120, **SETTINGS)
@given(option=st.sampled_from(["--duration", "--frame-interval", "--plate", "--strength-reduction", "--dt",
                               "--max-log-gb", "--seed"]),
       value=NUMBER_TEXT)
def test_sim_run_numbers_end_in_one_line_or_a_valid_run(runner, tmp_path, monkeypatch, option, value):
    import sim.run
    from slopewatch.cli import main

    seen = []

    def fake_run(scenario, out, **kwargs):
        seen.append(scenario)
        raise _Reached("reached the run")

    monkeypatch.setattr(sim.run, "run_scenario", fake_run)
    result = runner.invoke(main, ["sim", "run", "--scenario", "quick", "--quiet", "--out",
                                  str(tmp_path / "x.mcap"), option, value])
    assert result.exit_code in (1, 2), result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    errors = [ln for ln in result.stderr.splitlines() if ln.startswith("Error")]
    assert len(errors) == 1
    if seen:
        s = seen[0]
        assert _finite_numbers(s) and s.estimated_log_bytes() <= 1e12


@pytest.fixture(scope="module")
def small_log(tmp_path_factory) -> Path:
    from monitor.synthetic import write_crack_log

    path = tmp_path_factory.mktemp("prop") / "crack.mcap"
    write_crack_log(path, load_scenario("quick"), frames=8, crack_frame=5)
    return path


@settings(max_examples=15, **SETTINGS)
@given(speed=st.one_of(st.sampled_from(["nan", "-1", "0", "1e-300", "abc", "inf"]),
                       st.floats(min_value=1e4, max_value=1e300).map(repr)),
       every=st.one_of(st.integers(-3, 50).map(str), st.just("x")))
def test_replay_and_monitor_numbers(runner, small_log, speed, every):
    from slopewatch.cli import main

    before = hashlib.sha256(small_log.read_bytes()).hexdigest()
    for args in (["replay", str(small_log), "--speed", speed], ["monitor", str(small_log), "--every", every],
                 ["monitor", str(small_log), "--follow", "--stall-timeout", speed]):
        result = runner.invoke(main, args)
        assert result.exception is None or isinstance(result.exception, SystemExit), (args, result.exception)
        if result.exit_code:
            assert len([ln for ln in result.stderr.splitlines() if ln.startswith("Error")]) == 1, args
    assert hashlib.sha256(small_log.read_bytes()).hexdigest() == before


# --- log bytes: cuts, flips, appended garbage ------------------------------------------------

RECORDS = make_records(10, n=16, m=24)


@pytest.fixture(scope="module")
def log_bytes(tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("bytes") / "l.mcap"
    write_log(path, RECORDS)
    return path.read_bytes()


WRITTEN = {r.index: as_v2(r) for r in RECORDS if isinstance(r, Frame)}  # as a version-2 log stores them


def _same_frame(f: Frame) -> bool:
    want = WRITTEN.get(f.index)
    return want is not None and f.t == want.t and all(
        np.array_equal(getattr(f.particles, k), getattr(want.particles, k), equal_nan=True)
        for k in f.particles.__dataclass_fields__) and all(
        np.array_equal(getattr(f.contacts, k), getattr(want.contacts, k), equal_nan=True)
        for k in f.contacts.__dataclass_fields__)


def _records_closed(path: Path) -> list:
    """Every record by the file reader, the file closed however the read ends."""
    with open_log(path) as log:
        return list(log.records())


def _read_all(path: Path) -> tuple[list[Frame] | None, list[Frame] | None]:
    """Frames by the file reader and by the stream reader; None where LogFormatError ended it.

    Anything but LogFormatError (and LogWarning warnings) fails the test.
    """
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning but a LogWarning is a finding
        warnings.simplefilter("ignore", LogWarning)
        for read in (lambda: _records_closed(path),
                     lambda: list(read_stream(io.BytesIO(path.read_bytes())))):
            try:
                out.append([r for r in read() if isinstance(r, Frame)])
            except LogFormatError as exc:
                assert "\n" not in str(exc)
                out.append(None)
    return out[0], out[1]


@settings(max_examples=150, **SETTINGS)
@given(data=st.data())
def test_damaged_logs_raise_log_format_error_or_give_the_frames_written(tmp_path, log_bytes, data):
    raw = bytearray(log_bytes)
    kind = data.draw(st.sampled_from(["cut", "flip", "garbage", "flip+cut"]))
    if "flip" in kind:
        for _ in range(data.draw(st.integers(1, 3))):
            at = data.draw(st.integers(0, len(raw) - 1))
            raw[at] ^= 1 << data.draw(st.integers(0, 7))
    if "cut" in kind:
        raw = raw[:data.draw(st.integers(0, len(raw)))]
    if kind == "garbage":
        raw += data.draw(st.binary(min_size=1, max_size=64))
    path = tmp_path / "d.mcap"
    path.write_bytes(bytes(raw))
    before = hashlib.sha256(bytes(raw)).hexdigest()
    for frames in _read_all(path):
        if frames is not None:
            assert all(_same_frame(f) for f in frames), "a damaged log gave a frame that was never written"
            assert len(frames) <= len(WRITTEN)
            if kind == "garbage":
                assert len(frames) == len(WRITTEN)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before  # reading never writes


@settings(max_examples=60, **SETTINGS)
@given(cuts=st.lists(st.integers(0, 10**9), min_size=2, max_size=4))
def test_a_shorter_cut_never_yields_more_frames(tmp_path, log_bytes, cuts):
    cuts = sorted(c % (len(log_bytes) + 1) for c in cuts)
    counts = []
    for k, cut in enumerate(cuts):
        path = tmp_path / f"cut{k}.mcap"
        path.write_bytes(log_bytes[:cut])
        by_file, by_stream = _read_all(path)
        n = [len(f) if f is not None else 0 for f in (by_file, by_stream)]
        counts.append(n)
        for frames in (by_file, by_stream):
            if frames is not None:  # a prefix of what was written, in order
                assert [f.index for f in frames] == list(range(len(frames)))
    for shorter, longer in zip(counts, counts[1:]):
        assert shorter[0] <= longer[0] and shorter[1] <= longer[1]


@settings(max_examples=40, **SETTINGS)
@given(cut=st.integers(0, 10**9), flip=st.one_of(st.none(), st.integers(0, 10**9)))
def test_recover_writes_only_its_output_and_never_the_input(tmp_path, log_bytes, cut, flip):
    inputs, outputs = tmp_path / "in", tmp_path / "out"
    inputs.mkdir(exist_ok=True)
    outputs.mkdir(exist_ok=True)
    raw = bytearray(log_bytes[:cut % (len(log_bytes) + 1)])
    if flip is not None and raw:
        raw[flip % len(raw)] ^= 0x10
    src = inputs / "crashed.mcap"
    src.write_bytes(bytes(raw))
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file() and outputs not in p.parents}
    dest = outputs / "fixed.mcap"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        try:
            result = recover_log(src, dest)
        except LogFormatError:
            result = None
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file() and outputs not in p.parents}
    assert after == before  # the input and everything outside the output folder unchanged
    written = sorted(p.name for p in outputs.iterdir())
    assert written == (["fixed.mcap"] if result is not None else [])  # no partial or temporary file
    for p in outputs.iterdir():
        p.unlink()
    if result is not None:
        assert result["frames"] <= len(WRITTEN)
