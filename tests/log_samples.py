"""Seeded sample records for the frame-log tests, and helper processes for the follow tests.

Run as a script it is the "other process" of the follow/crash tests::

    python tests/log_samples.py copy SRC DST SEED [CUT]   # grow DST from SRC in random steps
    python tests/log_samples.py write DST N [--hang]      # LogWriter: N frames, report each
"""

from __future__ import annotations

import fcntl
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sim.frame import (  # noqa: E402
    BondBreak,
    BondCount,
    Contacts,
    Frame,
    Particles,
    PlateSample,
    ProbeSample,
    RunEnd,
)
from sim.log import LogWriter  # noqa: E402
from sim.scenario import Scenario  # noqa: E402

SCENARIO = Scenario().to_dict()
CODE_VERSION = "0.1.0-test"


def make_frame(index: int, t: float, n: int = 12, m: int = 20, seed: int = 0,
               extra: dict | None = None) -> Frame:
    """A frame with random but contract-abiding arrays (i < j, fn = fn_contact + fn_bond)."""
    rng = np.random.default_rng([seed, index])
    i = rng.integers(0, n - 1, m)
    j = np.minimum(i + 1 + rng.integers(0, 3, m), n - 1)
    fn_contact = rng.random(m) * 5.0
    bonded = (rng.random(m) < 0.6).astype(np.uint8)
    fn_bond = np.where(bonded == 1, rng.normal(0.0, 2.0, m), 0.0)
    particles = Particles.from_arrays(
        id=np.arange(n), x=rng.uniform(-0.1, 0.1, n), y=rng.uniform(-0.06, 0.04, n),
        vx=rng.normal(0, 1e-3, n), vy=rng.normal(0, 1e-3, n), omega=rng.normal(0, 0.1, n),
        radius=np.full(n, 0.0015) * (1 + 0.1 * rng.random(n)))
    contacts = Contacts.from_arrays(i=i, j=j, fn=fn_contact + fn_bond, fn_contact=fn_contact,
                                    fn_bond=fn_bond, ft=rng.random(m), bonded=bonded)
    return Frame(index=index, t=t, particles=particles, contacts=contacts, extra=extra or {})


def make_records(n_frames: int, seed: int = 0, n: int = 12, m: int = 20) -> list:
    """Frames interleaved with every scalar record kind (no RunEnd), in time order."""
    out: list = []
    for k in range(n_frames):
        t = 0.001 * k
        out.append(make_frame(k, t, n=n, m=m, seed=seed))
        out.append(ProbeSample(t=t, vx=1e-4 * k, vy=-2e-4 * k, n=7 if k else 0))
        out.append(PlateSample(t=t, x=-0.0625, y=0.04 - 5e-6 * k, fx=0.01 * k, fy=1.5 * k))
        if k % 2:
            out.append(BondBreak(t=t, i=k, j=k + 1, mode="shear" if k % 4 == 1 else "tension",
                                 x=0.001 * k, y=-0.002))
        out.append(BondCount(t=t, intact=1000 - k, broken_tension=k // 2, broken_shear=k - k // 2))
    return out


def write_log(target, records, finish: bool = True, compression: str = "none") -> RunEnd | None:
    """Write records with LogWriter; with ``finish`` end with a RunEnd and return it."""
    frames = [r for r in records if isinstance(r, Frame)]
    run_end = RunEnd(t=frames[-1].t if frames else 0.0, frames=len(frames), status="finished")
    w = LogWriter(target, SCENARIO, CODE_VERSION, compression=compression)
    for r in records:
        w.write_record(r)
    if finish:
        w.finish(run_end)
        return run_end
    w._out.target.stream.flush()
    return None


def as_v2(frame: Frame) -> Frame:
    """What a version-2 log gives back for ``frame``: every float rounded to float32 (and read
    as float64), ``fn_contact`` rebuilt as ``fn - fn_bond`` from the rounded values."""
    f32 = lambda a: np.asarray(a, np.float64).astype(np.float32).astype(np.float64)
    p, c = frame.particles, frame.contacts
    particles = Particles.from_arrays(id=p.id, x=f32(p.x), y=f32(p.y), vx=f32(p.vx), vy=f32(p.vy),
                                      omega=f32(p.omega), radius=f32(p.radius))
    contacts = Contacts.from_arrays(i=c.i, j=c.j, fn=f32(c.fn), fn_contact=f32(c.fn) - f32(c.fn_bond),
                                    fn_bond=f32(c.fn_bond), ft=f32(c.ft), bonded=c.bonded)
    return Frame(frame.index, frame.t, particles, contacts, extra=frame.extra)


def assert_records_equal(got: list, want: list, stored: int = 2) -> None:
    """Records equal field by field (arrays exactly, dtype included; NaN == NaN), ``want``'s
    frames as a version-``stored`` log stores them (:func:`as_v2`; 1: unchanged)."""
    assert len(got) == len(want), (len(got), len(want))
    if stored == 2:
        want = [as_v2(r) if isinstance(r, Frame) else r for r in want]
    for a, b in zip(got, want):
        assert type(a) is type(b), (a, b)
        if isinstance(a, Frame):
            assert (a.index, a.t) == (b.index, b.t)
            for part in ("particles", "contacts"):
                pa_, pb = getattr(a, part), getattr(b, part)
                for name in pa_.__dataclass_fields__:
                    x, y = getattr(pa_, name), getattr(pb, name)
                    assert x.dtype == y.dtype and np.array_equal(x, y), (part, name)
            assert a.extra.keys() == b.extra.keys()
            for name in a.extra:
                assert a.extra[name].dtype == b.extra[name].dtype
                assert np.array_equal(a.extra[name], b.extra[name])
        else:
            for name in a.__dataclass_fields__:
                x, y = getattr(a, name), getattr(b, name)
                assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), (a, b)


def _copy(src: str, dst: str, seed: int, cut: int | None) -> None:
    data = open(src, "rb").read()[:cut]
    rng = np.random.default_rng(seed)
    fd = os.open(dst, os.O_WRONLY | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX)
    pos = 0
    while pos < len(data):
        step = int(rng.choice([1, 7, 9, 64, 500, 4096]))
        os.write(fd, data[pos:pos + step])
        pos += step
        if rng.random() < 0.3:
            time.sleep(float(rng.random()) * 0.002)
    os.close(fd)  # releases the lock: the "writer" is gone


def _write(dst: str, n: int, hang: bool) -> None:
    w = LogWriter(dst, SCENARIO, CODE_VERSION)
    for k in range(n):
        w.write_frame(make_frame(k, 0.001 * k))
        w.write_probe(ProbeSample(t=0.001 * k, vx=0.0, vy=0.0, n=1))
        print(f"frame {k}", flush=True)
    if hang:
        time.sleep(600)  # until SIGKILLed, lock held
    w.finish()


if __name__ == "__main__":
    cmd, *args = sys.argv[1:]
    if cmd == "copy":
        _copy(args[0], args[1], int(args[2]), int(args[3]) if len(args) > 3 else None)
    elif cmd == "write":
        _write(args[0], int(args[1]), "--hang" in args)
    else:
        raise SystemExit(f"unknown command {cmd}")
