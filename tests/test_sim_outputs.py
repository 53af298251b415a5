"""sim.outputs: outputs never overwrite inputs; atomic writes leave no partial file."""

import os

import pytest

from sim.outputs import OutputError, atomic_output, refuse_overwriting_inputs


@pytest.fixture
def log(tmp_path):
    p = tmp_path / "run.mcap"
    p.write_bytes(b"the input")
    return p


@pytest.mark.parametrize("alias", ["same", "hard link", "symlink", "relative"])
def test_an_output_that_is_the_input_is_refused(tmp_path, log, alias, monkeypatch):
    if alias == "same":
        out = log
    elif alias == "hard link":
        out = tmp_path / "hard.parquet"
        os.link(log, out)
    elif alias == "symlink":
        out = tmp_path / "sym.parquet"
        out.symlink_to(log)
    else:
        monkeypatch.chdir(tmp_path / "..")
        out = os.path.join(tmp_path.name, ".", "run.mcap")
    with pytest.raises(OutputError, match="refusing to overwrite"):
        refuse_overwriting_inputs([out], [log])
    assert log.read_bytes() == b"the input"


def test_an_input_given_through_a_symlink_is_still_protected(tmp_path, log):
    link = tmp_path / "link.mcap"
    link.symlink_to(log)
    with pytest.raises(OutputError, match="is the input link.mcap"):
        refuse_overwriting_inputs([log], [link])


def test_unusable_output_files_fail_in_one_line(tmp_path, log):
    with pytest.raises(OutputError, match="folder .*nodir does not exist"):
        refuse_overwriting_inputs([tmp_path / "nodir" / "m.parquet"], [log])
    with pytest.raises(OutputError, match="is a folder"):
        refuse_overwriting_inputs([tmp_path], [log])
    with pytest.raises(OutputError, match="is not a folder"):
        refuse_overwriting_inputs([log / "m.parquet"], [])
    with pytest.raises(OutputError, match="given for two outputs"):
        refuse_overwriting_inputs([tmp_path / "a", tmp_path / "a"], [])
    refuse_overwriting_inputs([None, "-", tmp_path / "fine.parquet"], [None, "-", log])


def test_output_folders(tmp_path, log):
    refuse_overwriting_inputs([], [log], folders=[tmp_path / "new"])  # created later
    refuse_overwriting_inputs([], [log], folders=[tmp_path])  # a log beside its figures is fine
    figs = tmp_path / "figs"
    (figs / "seed1").mkdir(parents=True)
    (figs / "seed1" / "alarm.png").symlink_to(log)
    with pytest.raises(OutputError, match="seed1/alarm.png in the output folder is the input run.mcap"):
        refuse_overwriting_inputs([], [log], folders=[figs])
    with pytest.raises(OutputError, match="is a file, not a folder"):
        refuse_overwriting_inputs([], [], folders=[log])


def test_atomic_output_renames_on_success_and_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "t.parquet"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_output(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("writer failed")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.parquet"]
    with atomic_output(target) as tmp:
        assert tmp != target and tmp.parent == target.parent
        tmp.write_text("new")
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.parquet"]


def test_atomic_output_writes_devices_and_fifos_directly(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with atomic_output(fifo) as tmp:
        assert tmp == fifo
    with atomic_output("/dev/null") as tmp:
        assert str(tmp) == "/dev/null"
