"""sim.log follow mode against writers in other processes: random growth, SIGKILL, waiting
for the file, stalls. No wall-clock assertions: the timeouts only bound a hung test."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import pytest

from sim.frame import Frame, ProbeSample, RunEnd
from sim.log import LogTruncatedWarning, LogWriter, follow_log, open_log
from tests.log_samples import (
    CODE_VERSION,
    SCENARIO,
    assert_records_equal,
    make_frame,
    make_records,
    write_log,
)

SAMPLES = str(Path(__file__).with_name("log_samples.py"))


def _helper(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, SAMPLES, *args], **kw)


def _follow_all(path, **kw):
    follower = follow_log(path, **kw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = list(follower)
    return got, [w for w in caught if issubclass(w.category, LogTruncatedWarning)], follower


@pytest.mark.parametrize("seed", [1, 2])
def test_follow_a_file_growing_in_random_steps(tmp_path, seed):
    """Another process appends the log in random pieces (1 byte .. 4 kB, with pauses),
    splitting records and their headers anywhere: every record arrives once, intact, in order."""
    src, dst = tmp_path / "src.mcap", tmp_path / "dst.mcap"
    records = make_records(8, seed=seed)
    run_end = write_log(src, records)
    proc = _helper("copy", str(src), str(dst), str(seed))
    got, warned, follower = _follow_all(dst, wait_timeout=60)
    assert proc.wait(timeout=60) == 0
    assert not warned
    assert_records_equal(got, records + [run_end])
    assert follower.partial_reads > 0  # it really met records cut mid-way and waited


def test_follow_a_cut_file_stops_when_the_writer_is_gone(tmp_path):
    src, dst = tmp_path / "src.mcap", tmp_path / "dst.mcap"
    records = make_records(6, seed=4)
    write_log(src, records)
    with open_log(src) as log:
        refs = [r for r in log._frame_refs]
    cut = refs[4].offset + refs[4].length // 2  # inside the 5th frame's chunk
    proc = _helper("copy", str(src), str(dst), "3", str(cut))
    got, warned, _ = _follow_all(dst, wait_timeout=60)
    assert proc.wait(timeout=60) == 0
    frames = [r for r in got if isinstance(r, Frame)]
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert_records_equal(got, records[:len(got)])
    assert len(warned) == 1
    msg = str(warned[0].message)
    assert "read 4 complete frame(s)" in msg and "writer is gone" in msg and "byte" in msg


def test_sigkilled_writer_loses_nothing_flushed(tmp_path):
    """A real LogWriter in another process, followed live and then SIGKILLed: the follower
    and a later open_log both see every frame the writer reported as written."""
    path = tmp_path / "killed.mcap"
    n = 25
    proc = _helper("write", str(path), str(n), "--hang", stdout=subprocess.PIPE, text=True)
    got: list = []
    caught: list = []

    def follow():
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            got.extend(follow_log(path, wait_timeout=60))
        caught.extend(w)

    follower = threading.Thread(target=follow)
    follower.start()
    try:
        for k in range(n):
            assert proc.stdout.readline().strip() == f"frame {k}"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        proc.stdout.close()
    follower.join(timeout=60)
    assert not follower.is_alive()
    # the record of warnings is process-wide: a ResourceWarning from some other object that the
    # garbage collector happened to finalise meanwhile is not the follower's
    caught = [w for w in caught if not issubclass(w.category, ResourceWarning)]
    frames = [r for r in got if isinstance(r, Frame)]
    assert [f.index for f in frames] == list(range(n))
    assert_records_equal(frames, [make_frame(k, 0.001 * k) for k in range(n)])
    assert sum(isinstance(r, ProbeSample) for r in got) == n
    assert [w.category for w in caught] == [LogTruncatedWarning]
    assert "writer is gone" in str(caught[0].message)
    with pytest.warns(LogTruncatedWarning, match=rf"read {n} complete frame\(s\)"):
        log = open_log(path)
    with log:
        assert log.frame_count == n and not log.finished
        assert log.truncated_at == path.stat().st_size  # nothing half-written
        assert log.frame_at(0.0105).index == 10


def test_follower_started_before_the_file_exists(tmp_path):
    path = tmp_path / "later.mcap"
    got: list = []
    follower = threading.Thread(target=lambda: got.extend(follow_log(path, wait_timeout=60)))
    follower.start()
    records = make_records(3)
    run_end = write_log(path, records)  # same process: the lock is per open file, so it counts
    follower.join(timeout=60)
    assert_records_equal(got, records + [run_end])


def test_follower_gives_up_waiting_for_a_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such log after waiting"):
        list(follow_log(tmp_path / "never.mcap", wait_timeout=0.05))


def test_stall_timeout_gives_up_on_a_silent_live_writer(tmp_path):
    """A writer that holds its lock but writes nothing more is given up on after
    stall_timeout, with a warning; once it finishes, a new follower reads to the RunEnd."""
    path = tmp_path / "live.mcap"
    w = LogWriter(path, SCENARIO, CODE_VERSION)
    for k in range(10):
        w.write_frame(make_frame(k, 0.001 * k))
    got, warned, _ = _follow_all(path, stall_timeout=0.2)
    assert [f.index for f in got] == list(range(10))
    assert len(warned) == 1 and "no new data for 0.2 s" in str(warned[0].message)
    w.finish(RunEnd(t=0.009, frames=10, status="finished"))
    got, warned, follower = _follow_all(path)
    assert not warned and got[-1] == RunEnd(t=0.009, frames=10, status="finished")
    assert follower.finished and follower.scenario["name"] == SCENARIO["name"]


def test_a_new_writer_truncating_the_file_is_reported(tmp_path):
    from sim.log import LogFormatError

    path = tmp_path / "reused.mcap"
    write_log(path, make_records(4), finish=False)
    follower = follow_log(path, stall_timeout=30)
    first = next(follower)
    assert isinstance(first, Frame)
    os.truncate(path, 100)
    with pytest.raises(LogFormatError, match="shrank"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogTruncatedWarning)
            list(follower)
