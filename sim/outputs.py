"""Output paths: never overwrite an input, fail in one line before any work, write atomically.

Every command that writes files calls :func:`refuse_overwriting_inputs` once, before it
opens anything for writing (and before a long simulation or replay starts), and writes its
tables through :func:`atomic_output`, so that:

* an output that is the same file as an input -- the same path, a hard link or a symlink
  to it -- is refused (``monitor c.mcap --metrics-out c.mcap`` used to replace the log by
  a Parquet table);
* an output file whose folder is missing, or that is a folder, is refused with one line
  naming it (not a ``FileNotFoundError`` traceback after the run);
* an interrupted or failed writer leaves the previous file (or nothing), never a partial one.

Pure Python, no numpy: the CLIs call it before importing anything heavy.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> log = d / "run.mcap"; _ = log.write_bytes(b"log")
>>> refuse_overwriting_inputs([d / "metrics.parquet"], [log])      # fine
>>> refuse_overwriting_inputs([log], [log])
Traceback (most recent call last):
...
sim.outputs.OutputError: ...run.mcap: the output is the input run.mcap (refusing to overwrite it)
>>> with atomic_output(d / "t.txt") as tmp:
...     _ = tmp.write_text("done")
>>> (d / "t.txt").read_text()
'done'
"""

from __future__ import annotations

import contextlib
import os
import stat
from pathlib import Path
from typing import Iterable, Iterator

__all__ = ["BROKEN_PIPE_MESSAGE", "OutputError", "atomic_output", "refuse_overwriting_inputs", "silence_stdout"]

#: What a command says when the reader of its stdout goes away (``| head``).
BROKEN_PIPE_MESSAGE = "stdout: the reader closed the pipe; output stopped early"

#: What the commands write into an output folder (figures, tables, reports); a file of these
#: kinds already in the folder is checked against the inputs. Run logs (.mcap) are not: the
#: run cache names them by a hash, and a log beside its figures is the usual layout.
WRITTEN_SUFFIXES = frozenset({".png", ".svg", ".parquet", ".md", ".json", ".csv"})
#: A folder walk stops after this many entries (a report folder holds a few hundred).
_MAX_WALK = 20_000

PathLike = str | os.PathLike


class OutputError(ValueError):
    """An output path is unusable or would overwrite an input; the message names it."""


def _same(a: Path, b: Path) -> bool:
    """Same file: equal after resolving symlinks, or the same inode (hard link)."""
    try:
        if a.resolve() == b.resolve():
            return True
    except (OSError, RuntimeError):  # a symlink loop
        pass
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist
        return False


def _present(paths: Iterable[PathLike | None]) -> list[Path]:
    return [Path(p) for p in paths if p is not None and str(p) != "-"]


def refuse_overwriting_inputs(outputs: Iterable[PathLike | None] = (), inputs: Iterable[PathLike | None] = (),
                              *, folders: Iterable[PathLike | None] = ()) -> None:
    """Raise :class:`OutputError` when an output would overwrite an input or cannot be written.

    Parameters
    ----------
    outputs : paths of output files (None and ``"-"`` are skipped)
        Each must not be the same file as an input (path, hard link or symlink), must not
        be a folder, and its folder must exist.
    inputs : paths of the files the command reads (None and ``"-"`` are skipped)
    folders : output folders (created later if missing)
        Each must not be a file; every figure/table file already inside it
        (:data:`WRITTEN_SUFFIXES`, any depth) must not be an input.
    """
    ins = _present(inputs)
    outs = _present(outputs)
    for k, out in enumerate(outs):
        for other in outs[:k]:
            if _same(out, other):
                raise OutputError(f"{out}: given for two outputs")
    for out in outs:
        for src in ins:
            if _same(out, src):
                raise OutputError(f"{out}: the output is the input {src.name} (refusing to overwrite it)")
        if out.is_dir():
            raise OutputError(f"{out}: is a folder (give a file name)")
        parent = out.parent
        if not parent.is_dir():
            what = "is not a folder" if parent.exists() else "does not exist"
            raise OutputError(f"{out}: cannot write there, folder {parent} {what}")
    for folder in _present(folders):
        for src in ins:
            if _same(folder, src):
                raise OutputError(f"{folder}: the output folder is the input {src.name}")
        if folder.exists() and not folder.is_dir():
            raise OutputError(f"{folder}: is a file, not a folder")
        if not folder.is_dir() or not ins:
            continue
        for k, path in enumerate(folder.rglob("*")):
            if k >= _MAX_WALK:
                break
            if path.suffix.lower() in WRITTEN_SUFFIXES:
                for src in ins:
                    if _same(path, src):
                        raise OutputError(f"{folder}: {path.relative_to(folder)} in the output folder is the "
                                          f"input {src.name} (refusing to overwrite it)")


@contextlib.contextmanager
def atomic_output(path: PathLike) -> Iterator[Path]:
    """Write to a temporary name beside ``path``; rename it to ``path`` when the block ends.

    On an exception the temporary file is removed and ``path`` is left as it was. A target
    that exists and is not a regular file (``/dev/stdout``, a FIFO, ``/dev/full``) is
    written directly: renaming over a device would replace the device.
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except OSError:
        mode = None
    if mode is not None and not stat.S_ISREG(mode):
        yield path
        return
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:  # name the file the user gave, not the temporary one
        with contextlib.suppress(OSError):
            tmp.unlink()
        reason = (exc.strerror or str(exc)).replace(str(tmp), str(path))
        raise OSError(exc.errno, reason, str(path)) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def silence_stdout() -> None:
    """Point stdout at /dev/null after a broken pipe, so the flush at exit cannot fail again
    (Python would print an 'Exception ignored' block)."""
    import sys

    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError):
        pass
