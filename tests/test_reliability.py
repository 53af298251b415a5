"""Issue 11, case by case: no traceback, no destroyed input, no silent wrong result, no write
outside the folder named. Each test is one of the issue's cases (through the CLI where the
user met it); the property-based versions are in test_properties.py.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import os
import shutil
import struct
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from monitor.synthetic import write_crack_log
from slopewatch.cli import main
from sim.frame import Frame, Particles
from sim.log import LogDamageWarning, LogFormatError, LogWriter, open_log, read_stream
from sim.scenario import Scenario, ScenarioError, load_scenario

from .log_samples import CODE_VERSION, make_records, write_log

ROOT = Path(__file__).resolve().parent.parent
QUICK = (ROOT / "sim" / "scenarios" / "quick.toml").read_text()


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def one_line_error(result, *needles: str) -> str:
    """The command failed with exactly one 'Error: ...' line and no traceback."""
    assert result.exit_code != 0, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert "Traceback" not in result.stderr
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("Error")]  # progress lines aside
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def crack_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("crack") / "crack.mcap"
    write_crack_log(path, load_scenario("quick"), frames=30, crack_frame=20)
    return path


@pytest.fixture
def log(tmp_path, crack_log) -> Path:
    """A private copy of the synthetic crack log (a test may try to destroy it)."""
    p = tmp_path / "c.mcap"
    shutil.copy(crack_log, p)
    return p


def chunk_offsets(raw: bytes) -> list[int]:
    """File offsets of the Chunk records of an MCAP file, in order."""
    out, pos = [], 8
    while pos + 9 <= len(raw):
        op, length = struct.unpack_from("<BQ", raw, pos)
        if op == 0x02:  # footer
            break
        if op == 0x06:
            out.append(pos)
        pos += 9 + length
    return out


# --- destroyed or lost data ----------------------------------------------------------------


def _alias(kind: str, log: Path) -> Path:
    if kind == "same":
        return log
    alias = log.with_name(f"{kind}.out")
    if kind == "hard":
        os.link(log, alias)
    else:
        alias.symlink_to(log)
    return alias


@pytest.mark.parametrize("kind", ["same", "hard", "sym"])
@pytest.mark.parametrize("command", [
    ["monitor", "{log}", "--metrics-out", "{out}"],
    ["monitor", "{log}", "--mcap-out", "{out}"],
    ["replay", "{log}", "--metrics-out", "{out}"],
    ["log", "recover", "{log}", "{out}"],
])
def test_an_output_resolving_to_the_input_is_refused(runner, log, kind, command):
    before = digest(log)
    out = _alias(kind, log)
    args = [a.format(log=log, out=out) for a in command]
    one_line_error(runner.invoke(main, args), "refusing to overwrite")
    assert digest(log) == before


@pytest.mark.parametrize("command, name", [
    (["log", "export", "{log}", "--out", "{dir}"], "particles.parquet"),
    (["replay", "{log}", "--plots", "{dir}"], "e_velocity.png"),
])
def test_an_output_folder_holding_a_link_to_the_input_is_refused(runner, log, tmp_path, command, name):
    before = digest(log)
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / name).symlink_to(log)
    one_line_error(runner.invoke(main, [a.format(log=log, dir=folder) for a in command]), "refusing to overwrite")
    assert digest(log) == before


def test_monitor_with_its_region_file_as_metrics_out_is_refused(runner, log, tmp_path):
    regions = tmp_path / "r.toml"
    regions.write_text('[[region]]\nname = "II"\npolygon_mm = [[-50, -30], [50, -30], [50, 30], [-50, 30]]\n')
    before = digest(regions)
    one_line_error(runner.invoke(main, ["monitor", str(log), "--regions", str(regions),
                                        "--metrics-out", str(regions)]), "refusing to overwrite")
    assert digest(regions) == before


def test_sim_run_onto_its_scenario_file_is_refused(runner, tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(QUICK)
    one_line_error(runner.invoke(main, ["sim", "run", "--scenario", str(scenario), "--out", str(scenario),
                                        "--quiet"]), "refusing to overwrite")
    assert scenario.read_text() == QUICK


@pytest.mark.parametrize("with_monitor", [True, False])
def test_sim_run_onto_a_log_another_simulator_writes_is_refused(runner, tmp_path, with_monitor):
    path = tmp_path / "live.mcap"
    writer = LogWriter(path, Scenario().to_dict(), CODE_VERSION)  # holds the writer's lock
    try:
        for record in make_records(3):
            writer.write_record(record)
        before = digest(path)
        args = ["sim", "run", "--scenario", "quick", "--quiet", "--out", str(path)]
        one_line_error(runner.invoke(main, args + (["--monitor"] if with_monitor else [])),
                       "another process is writing this log")
        assert path.exists() and digest(path) == before  # neither unlinked nor emptied
    finally:
        writer.finish()


def test_a_failed_export_leaves_no_partial_tables(runner, log, tmp_path):
    raw = bytearray(log.read_bytes())
    late = chunk_offsets(bytes(raw))[-5]
    raw[late + 9 + 60] ^= 0xFF  # inside a late chunk: it fails (zstd or CRC) halfway through the export
    log.write_bytes(bytes(raw))
    out = tmp_path / "export"
    out.mkdir()
    one_line_error(runner.invoke(main, ["log", "export", str(log), "--out", str(out)]), f"chunk at byte {late}: ")
    assert list(out.iterdir()) == []


# --- safety: names into cache file names -------------------------------------------------------


def test_a_scenario_name_with_a_path_is_refused(tmp_path):
    bad = tmp_path / "esc.toml"
    bad.write_text(QUICK.replace('name = "quick"', 'name = "../ESCAPED"'))
    with pytest.raises(ScenarioError, match="name '../ESCAPED' must be"):
        load_scenario(bad)
    bad.write_text(QUICK.replace("A = -22.5", '"../P" = -22.5').replace('position = "A"', 'position = "B"'))
    with pytest.raises(ScenarioError, match="plate position name '../P'"):
        load_scenario(bad)


def test_run_cache_names_stay_inside_the_runs_folder(tmp_path):
    from replay.studies.batch import run_log_path

    # a Scenario built in code skips validation: the file name is still made safe
    s = dataclasses.replace(load_scenario("quick"), name="../../ESCAPED")
    path = run_log_path(s, tmp_path / "runs")
    assert path.parent == tmp_path / "runs" and "/" not in path.name and not path.name.startswith(".")


def test_sweep_with_an_escaping_name_writes_nothing(runner, tmp_path):
    (tmp_path / "esc.toml").write_text(QUICK.replace('name = "quick"', 'name = "../ESCAPED"'))
    spec = tmp_path / "spec.toml"
    spec.write_text('scenario = "esc.toml"\n[parameters]\nseed = [1]\n')
    one_line_error(runner.invoke(main, ["sweep", str(spec), "--out", str(tmp_path / "out")]), "ESCAPED")
    assert not list(tmp_path.rglob("*ESCAPED*"))


# --- silent wrong results: the log's scenario ----------------------------------------------------


def test_a_changed_digit_in_the_metadata_is_caught_by_the_attachment(runner, log):
    raw = log.read_bytes()
    assert raw.count(b'"x": -0.0225') >= 2  # the metadata, then the CRC'd attachment
    log.write_bytes(raw.replace(b'"x": -0.0225', b'"x": -0.0525', 1))
    one_line_error(runner.invoke(main, ["log", "info", str(log)]), "differs from the CRC-checked scenario.json")
    one_line_error(runner.invoke(main, ["replay", str(log)]), "differs from the CRC-checked")
    one_line_error(runner.invoke(main, ["monitor", "-"], input=log.read_bytes()), "differs from the CRC-checked")


@pytest.mark.parametrize("change, message", [
    (lambda s: s["box"].update(width=-0.1), "box.width must be > 0"),
    (lambda s: s.pop("plate"), "has no 'plate'"),
    (lambda s: s["plate"].pop("x"), "'plate' lacks x"),
    (lambda s: s["run"].update(frame_interval="1 ms"), "run.frame_interval must be a finite number"),
    (lambda s: s.update(name="../x"), "name '../x' must be"),
])
def test_a_foreign_log_with_a_bad_scenario_is_refused(runner, tmp_path, change, message):
    scenario = load_scenario("quick").to_dict()
    change(scenario)
    path = tmp_path / "foreign.mcap"
    write_log_with(path, scenario)
    for command in (["replay", str(path)], ["monitor", str(path)]):
        one_line_error(runner.invoke(main, command), "the log's scenario", message)


def write_log_with(path: Path, scenario: dict) -> None:
    with LogWriter(path, scenario, CODE_VERSION) as w:
        for r in make_records(3):
            w.write_record(r)


# --- silent wrong results: frames ---------------------------------------------------------------


@pytest.mark.parametrize("mutate, message", [
    (lambda p: p["x"].__setitem__(3, np.nan), "particle x not finite"),
    (lambda p: p["id"].__setitem__(4, 5), "particle ids repeat"),
    (lambda p: p["id"].__setitem__(11, -5), "particle id -5 is outside 0..11"),
    (lambda p: p["id"].__setitem__(11, 2_000_000_000), "particle id 2000000000 is outside"),
    (lambda p: p["radius"].__setitem__(0, 0.0), "radius is <= 0"),
])
def test_frames_breaking_the_contract_are_refused_on_read(tmp_path, mutate, message):
    records = make_records(6)
    bad = []
    for r in records:
        if isinstance(r, Frame) and r.index == 4:
            p = {k: np.array(getattr(r.particles, k)) for k in r.particles.__dataclass_fields__}
            mutate(p)
            r = dataclasses.replace(r, particles=Particles.from_arrays(**p))
        bad.append(r)
    path = tmp_path / "bad.mcap"
    write_log(path, bad)
    with open_log(path) as lf, pytest.raises(LogFormatError, match=message) as info:
        list(lf.frames())
    assert "chunk at byte" in str(info.value) and "frame 4" in str(info.value)
    with open(path, "rb") as f, pytest.raises(LogFormatError, match=message):
        list(read_stream(f))


def test_a_huge_particle_id_allocates_nothing(tmp_path, runner):
    records = make_records(3)
    f = records[0]
    p = {k: np.array(getattr(f.particles, k)) for k in f.particles.__dataclass_fields__}
    p["id"][-1] = 2_000_000_000
    records[0] = dataclasses.replace(f, particles=Particles.from_arrays(**p))
    path = tmp_path / "big.mcap"
    write_log(path, records)
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    one_line_error(runner.invoke(main, ["monitor", str(path)]), "outside 0..11")
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 500_000  # KiB: far below 9 GiB


# --- silent wrong results: damaged bytes on the scan paths ------------------------------------


def test_a_flipped_chunk_opcode_on_a_stream_is_warned_about(log):
    raw = bytearray(log.read_bytes())
    raw[chunk_offsets(bytes(raw))[10]] ^= 0x80  # 0x06 -> 0x86: a "private" record
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frames = [r for r in read_stream(__import__("io").BytesIO(bytes(raw))) if isinstance(r, Frame)]
    assert len(frames) < 30
    assert any(issubclass(w.category, LogDamageWarning) and "unknown record (opcode 0x86" in str(w.message)
               for w in caught)


def test_a_flipped_chunk_length_is_reported_as_damage_not_as_a_cut(log, runner):
    raw = bytearray(log.read_bytes())
    at = chunk_offsets(bytes(raw))[10]
    struct.pack_into("<Q", raw, at + 1, struct.unpack_from("<Q", raw, at + 1)[0] + 4096)
    one_line_error(runner.invoke(main, ["monitor", "-"], input=bytes(raw)), "damaged length field")
    raw = bytearray(log.read_bytes())
    struct.pack_into("<Q", raw, at + 1, 1 << 29)  # past the end of the file
    one_line_error(runner.invoke(main, ["monitor", "-"], input=bytes(raw)), "damaged length field")


def test_log_info_reports_crc_failures_and_trailing_bytes(log, runner):
    good = log.read_bytes()
    raw = bytearray(good)
    raw[chunk_offsets(bytes(raw))[10] + 9 + 200] ^= 0x01
    log.write_bytes(bytes(raw))
    result = runner.invoke(main, ["log", "info", str(log)])
    assert result.exit_code == 0 and "DAMAGED   1 chunk(s)" in result.stdout and "CRC mismatch" in result.stdout
    j = json.loads(runner.invoke(main, ["log", "info", "--json", str(log)]).stdout)
    assert len(j["damaged"]) == 1
    log.write_bytes(good + b"appended garbage")
    result = runner.invoke(main, ["log", "info", str(log)])
    assert result.exit_code == 0 and "16 trailing byte(s) after the end of the log" in result.stderr


# --- silent wrong results: regions and scenarios ------------------------------------------------


@pytest.mark.parametrize("polygon, message", [
    ("[[0, 0], [10, 0], [20, 0]]", "has no area"),
    ("[[0, 0], [10, 0], [10, 0], [0, 0]]", "has no area"),
    ("[[-40, -20], [40, 25], [40, -20], [-40, 20]]", "edges 1 and 3 cross"),
    ("[[0, 0], [10, 0]]", ">= 3"),
])
def test_bad_region_polygons_are_refused(runner, log, tmp_path, polygon, message):
    regions = tmp_path / "r.toml"
    regions.write_text(f'[[region]]\nname = "II"\npolygon_mm = {polygon}\n')
    one_line_error(runner.invoke(main, ["monitor", str(log), "--regions", str(regions)]), "r.toml", message)


def test_a_region_holding_no_grain_is_warned_about(runner, log, tmp_path):
    regions = tmp_path / "r.toml"
    regions.write_text('[[region]]\nname = "II"\npolygon_mm = [[500, 500], [600, 500], [600, 600], [500, 600]]\n')
    result = runner.invoke(main, ["monitor", str(log), "--regions", str(regions)])
    assert result.exit_code == 0
    assert "warning: region 'II' holds no grain of the first frame" in result.stderr


@pytest.mark.parametrize("text, message", [
    (QUICK.split("[box]")[0] + "[pile]" + QUICK.split("[pile]")[1], r"needs the section\(s\) \[box\]"),
    ('name = "x"\n', r"\[box\], \[pile\], \[plate\], \[run\]"),
    ("", r"\[box\], \[pile\], \[plate\], \[run\]"),
    (QUICK.replace("A = -22.5, B = -32.5, C = -42.5", "a = -22.5, A = -40"), "A, a are the same position"),
    (QUICK.replace("dt_s = 0 ", "dt_s = 1e-5 ").replace("speed_mm_s = 20", "speed_mm_s = 1e9"),
     "at least a grain radius"),
    (QUICK.replace("duration_s = 0.25", "duration_s = inf"), "run.duration_s must be a finite number"),
], ids=["no-box", "only-name", "empty", "clashing-positions", "plate-1e9-mm-s", "duration-inf"])
def test_incomplete_or_unphysical_scenarios_are_refused(tmp_path, text, message):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)


def test_dev_null_is_not_a_scenario():
    with pytest.raises(ScenarioError, match="needs the section"):
        load_scenario("/dev/null")


def test_a_plate_crossing_a_grain_radius_per_step_is_refused_at_run_time():
    s = load_scenario("quick")
    s.check_time_step(2e-6)  # the quick run's automatic step: 40 nm per step
    fast = dataclasses.replace(s, plate=dataclasses.replace(s.plate, speed=1e6))  # 1e9 mm/s
    with pytest.raises(ScenarioError, match="plate.speed = 1e\\+09 mm/s moves the plate"):
        fast.check_time_step(2e-6)


# --- tracebacks -> one line ---------------------------------------------------------------------


@pytest.mark.parametrize("where, message", [
    ("nodir/x", "does not exist"), ("", "is a "), ("file/x", "is not a folder"),
])
def test_outputs_into_missing_folders_or_onto_folders(runner, log, tmp_path, where, message):
    (tmp_path / "file").write_text("x")
    target = str(tmp_path / where) if where else str(tmp_path)
    for command in (["sim", "run", "--scenario", "quick", "--quiet", "--out", target],
                    ["replay", str(log), "--metrics-out", target],
                    ["monitor", str(log), "--metrics-out", target],
                    ["monitor", str(log), "--mcap-out", target],
                    ["log", "recover", str(log), target]):
        line = one_line_error(runner.invoke(main, command), message)
        assert str(log) not in line  # the output is named, not the input


def test_outputs_under_proc(runner, log):
    one_line_error(runner.invoke(main, ["replay", str(log), "--plots", "/proc/slopewatch-figs"]), "/proc/")
    one_line_error(runner.invoke(main, ["log", "export", str(log), "--out", "/proc/slopewatch-x"]), "/proc/")
    one_line_error(runner.invoke(main, ["monitor", str(log), "--mcap-out", "/proc/x.mcap"]), "/proc/x.mcap")


def test_a_full_disk_is_one_line(runner, log, tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    def full(table, where, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(where))

    monkeypatch.setattr(pq, "write_table", full)
    out = tmp_path / "m.parquet"
    one_line_error(runner.invoke(main, ["replay", str(log), "--metrics-out", str(out)]), "No space left on device")
    one_line_error(runner.invoke(main, ["monitor", str(log), "--metrics-out", str(out)]), "No space left on device")
    assert not out.exists() and not list(tmp_path.glob(".*partial"))


def test_non_utf8_toml_files_are_one_line(runner, log, tmp_path):
    bad = b"# \xe9\n"
    (tmp_path / "s.toml").write_bytes(bad + QUICK.encode())
    (tmp_path / "r.toml").write_bytes(bad + b'[[region]]\nname = "II"\npolygon_mm = [[0,0],[1,0],[1,1]]\n')
    (tmp_path / "w.toml").write_bytes(bad + b'scenario = "quick"\n[parameters]\nseed = [1]\n')
    one_line_error(runner.invoke(main, ["sim", "pack", "--scenario", str(tmp_path / "s.toml")]), "s.toml: not UTF-8")
    one_line_error(runner.invoke(main, ["monitor", str(log), "--regions", str(tmp_path / "r.toml")]),
                   "r.toml: not UTF-8")
    one_line_error(runner.invoke(main, ["sweep", str(tmp_path / "w.toml"), "--out", str(tmp_path / "o")]),
                   "w.toml: not UTF-8")


@pytest.mark.parametrize("option, value, message", [
    ("--duration", "inf", "run.duration must be a finite number"),
    ("--duration", "nan", "run.duration must be a finite number"),
    ("--frame-interval", "nan", "run.frame_interval must be a finite number"),
    ("--plate", "nan", "plate.x must be a finite number"),
    ("--strength-reduction", "inf", "strength_reduction must be a finite number"),
    ("--duration", "1e300", "above the 5 GB limit"),
    ("--frame-interval", "1e-9", "above the 5 GB limit"),
    ("--dt", "1e-300", "run.dt = 1e-300 s is below 1e-12 s"),
    ("--dt", "1e-11", "time steps, more than 1e+09"),
])
def test_sim_run_numbers_are_checked_before_any_work(runner, tmp_path, option, value, message):
    one_line_error(runner.invoke(main, ["sim", "run", "--scenario", "quick", "--quiet", option, value,
                                        "--out", str(tmp_path / "x.mcap"), "--cache-dir", str(tmp_path / "c")]),
                   message)
    assert not (tmp_path / "c").exists()  # refused before packing


def test_max_log_gb_raises_the_limit():
    from sim.run import check_log_size

    s = load_scenario("quick").with_overrides(frame_interval=2e-7)  # about 17 GB of log
    with pytest.raises(ScenarioError, match="raise --max-log-gb"):
        check_log_size(s, 5e9)
    assert check_log_size(s, 1e12) > 5e9


@pytest.mark.parametrize("speed, ok", [("1e-300", False), ("nan", False), ("inf", True), ("1e6", True)])
def test_replay_speed(runner, log, speed, ok):
    result = runner.invoke(main, ["replay", str(log), "--speed", speed])
    if ok:
        assert result.exit_code == 0, result.output
    else:
        one_line_error(result, "speed must be a number")


def test_monitor_blames_the_output_not_the_input(runner, log, tmp_path):
    line = one_line_error(runner.invoke(main, ["monitor", str(log), "--metrics-out",
                                               str(tmp_path / "nodir" / "m.parquet")]))
    assert "nodir" in line and "no such log file" not in line


def test_a_corrupt_cached_pile_is_rebuilt_with_a_warning(tmp_path, pile_cache, quick_pile):
    from sim.packing import PileCacheWarning, load_or_build_pile

    cache = tmp_path / "piles"
    shutil.copytree(pile_cache, cache)
    pile_file = cache / Path(quick_pile.facts["path"]).name
    good = pile_file.read_bytes()
    for damage in (good[: len(good) // 2], good[:100] + bytes([good[100] ^ 0xFF]) + good[101:]):
        pile_file.write_bytes(damage)
        with pytest.warns(PileCacheWarning, match=f"{pile_file.name}: unreadable cached pile"):
            pile = load_or_build_pile(load_scenario("quick"), cache)
        assert not pile.facts["cached"] and pile.n_particles == quick_pile.n_particles
        assert load_or_build_pile(load_scenario("quick"), cache).facts["cached"]  # rewritten


def test_a_damaged_cached_run_log_is_not_reused(tmp_path, crack_log):
    from replay.studies.batch import RunCacheWarning, is_finished_log

    path = tmp_path / "run.mcap"
    shutil.copy(crack_log, path)
    assert is_finished_log(path)
    raw = bytearray(path.read_bytes())
    raw[chunk_offsets(bytes(raw))[12] + 9 + 100] ^= 0x01
    path.write_bytes(bytes(raw))
    # zstd chunks (format 3): a flipped byte fails the decompression or, past it, the CRC
    with pytest.warns(RunCacheWarning, match="run.mcap: cached run log not reused .*(CRC mismatch|corrupt zstd chunk)"):
        assert not is_finished_log(path)


def test_a_closed_output_pipe_gives_one_line(crack_log):
    reader = "import sys; sys.stdin.close()"  # the reader goes away before reading
    shell = (f"{sys.executable} -m slopewatch monitor --json {crack_log} | "
             f"{sys.executable} -c '{reader}'; exit ${{PIPESTATUS[0]}}")
    result = subprocess.run(shell, shell=True, executable="/bin/bash", capture_output=True, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert result.returncode == 1
    assert result.stderr.strip() == "Error: stdout: the reader closed the pipe; output stopped early"


# --- hangs and unbounded work -------------------------------------------------------------------


def test_stall_timeout_ends_a_follow_of_an_empty_or_missing_file(runner, tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    # both return (a follow that never ended would hang here) with the stall named
    one_line_error(runner.invoke(main, ["monitor", str(empty), "--follow", "--stall-timeout", "0.3"]),
                   "empty file and no writer after 0.3 s")
    one_line_error(runner.invoke(main, ["monitor", str(tmp_path / "never.mcap"), "--follow",
                                        "--stall-timeout", "0.3"]), "never.mcap")


def test_packing_without_gravity_is_refused(tmp_path):
    from sim.packing import PackingError, build_bed

    s = load_scenario("quick")
    s = dataclasses.replace(s, run=dataclasses.replace(s.run, gravity=0.0))
    with pytest.raises(PackingError, match="gravity_m_s2 = 0: the rained grains would take"):
        build_bed(s)
    slow = dataclasses.replace(s, run=dataclasses.replace(s.run, gravity=9.81),
                               packing=dataclasses.replace(s.packing, settle_time=1e9))
    with pytest.raises(PackingError, match="settling is limited"):
        build_bed(slow)


def test_a_fifo_given_as_a_log_file_is_refused_not_waited_on(runner, tmp_path):
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    for command in (["log", "info", str(fifo)], ["replay", str(fifo)], ["monitor", str(fifo)],
                    ["monitor", str(fifo), "--follow"]):
        one_line_error(runner.invoke(main, command), "not a regular file")


def test_a_sweep_of_too_many_runs_is_refused(runner, tmp_path):
    spec = tmp_path / "big.toml"
    seeds = ", ".join(str(k) for k in range(200))
    spec.write_text(f'scenario = "quick"\n[parameters]\nseed = [{seeds}]\n"plate.speed_mm_s" = [{seeds}]\n')
    one_line_error(runner.invoke(main, ["sweep", str(spec), "--out", str(tmp_path / "o")]),
                   "40000 combinations, more than 10000")
    assert not (tmp_path / "o").exists()


def test_a_permutation_of_particle_ids_is_a_valid_frame():
    f = make_records(1)[0]
    p = {k: np.array(getattr(f.particles, k))[::-1] for k in f.particles.__dataclass_fields__}
    assert dataclasses.replace(f, particles=Particles.from_arrays(**p)).check() is not None
