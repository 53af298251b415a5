"""Benchmark of the frame log (sim.log): encode/decode cost, bytes per frame, follow latency.

Synthetic frames the size of the paper's pile: 1637 grains on a jittered triangular lattice
(ids in order, one radius, small velocities) and ~4000 contacts (neighbour pairs, random
forces, most bonded), so compression sees data shaped like the simulator's.

    python benchmarks/bench_log.py [--frames 200] [--latency-frames 1000] [--json] [--real LOG]

Format options (issue 12): bytes per frame, encode and decode cost of version 1 (float64) and
of the steps to versions 2 and 3 -- float32, dropping what can be rebuilt (ids 0..n-1,
``fn_contact`` = fn - fn_bond), contact indices as differences, float32 byte planes, lz4/zstd
buffer compression (v2), narrow differences and the message compressed with its MCAP chunk
(v3) -- measured on the same frames in one run. ``--real LOG`` takes the frames of a log the
simulator wrote instead of the synthetic ones (real forces compress differently).

Follow latency: a writer process writes one frame every ``--interval`` s and records
``time.monotonic()`` (system-wide on Linux) just before ``write_frame`` and just after it
returns (flushed); this process follows the file and records when each frame is yielded.
Figures are noisy on a shared machine: compare the ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import lz4.frame
import numpy as np
import zstandard

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.frame import Contacts, Frame, Particles, ProbeSample  # noqa: E402
from sim.log import LogWriter, follow_log, open_log  # noqa: E402
from sim.log.format import decode_frame, encode_frame  # noqa: E402

N_PARTICLES, N_CONTACTS = 1637, 4000


def synthetic_frame(index: int, seed: int = 0) -> Frame:
    """A paper-sized frame: jittered triangular lattice of 3 mm grains, neighbour contacts."""
    rng = np.random.default_rng([seed, index])
    d = 0.003
    cols = 60
    k = np.arange(N_PARTICLES)
    row, col = np.divmod(k, cols)
    x = -0.09 + col * d + (row % 2) * d / 2 + rng.normal(0, 1e-5, N_PARTICLES)
    y = -0.0585 + row * d * np.sqrt(3) / 2 + rng.normal(0, 1e-5, N_PARTICLES)
    i = rng.integers(0, N_PARTICLES - cols - 1, N_CONTACTS)
    j = i + rng.choice([1, cols, cols + 1], N_CONTACTS)
    fn_contact = rng.exponential(2.0, N_CONTACTS)
    bonded = (rng.random(N_CONTACTS) < 0.9).astype(np.uint8)
    fn_bond = np.where(bonded == 1, rng.normal(0.0, 1.0, N_CONTACTS), 0.0)
    particles = Particles.from_arrays(id=k, x=x, y=y, vx=rng.normal(0, 1e-4, N_PARTICLES),
                                      vy=rng.normal(0, 1e-4, N_PARTICLES),
                                      omega=rng.normal(0, 1e-2, N_PARTICLES),
                                      radius=np.full(N_PARTICLES, d / 2))
    contacts = Contacts.from_arrays(i=i, j=j, fn=fn_contact + fn_bond, fn_contact=fn_contact,
                                    fn_bond=fn_bond, ft=rng.exponential(0.5, N_CONTACTS), bonded=bonded)
    return Frame(index=index, t=1e-3 * index, particles=particles, contacts=contacts)


def _per_call(fn, n: int) -> float:
    """Median seconds per call over n calls."""
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_codec(frames: list[Frame]) -> dict[str, float]:
    blobs = [encode_frame(f) for f in frames]
    n = len(frames)
    enc = _per_call(lambda: encode_frame(frames[0]), n)
    dec = _per_call(lambda: decode_frame(blobs[0], "bench"), n)
    return {"arrow_encode_ms": enc * 1e3, "arrow_decode_ms": dec * 1e3,
            "arrow_message_bytes": len(blobs[0])}


def _ipc(cols: dict, compression: str | None):
    import pyarrow as pa

    arrays = [pa.ListArray.from_arrays(pa.array([0, len(v)], pa.int32()), pa.array(v)) for v in cols.values()]
    batch = pa.RecordBatch.from_arrays(arrays, names=list(cols))
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, batch.schema, options=pa.ipc.IpcWriteOptions(compression=compression)) as w:
        w.write_batch(batch)
    return sink.getvalue()


def _step_columns(f: Frame, drop: bool, delta: bool) -> dict:
    """The intermediate layouts on the way to version 2 (float32, columns as plain arrays)."""
    p, c = f.particles, f.contacts
    cols = {"index": np.array([f.index]), "t": np.array([f.t])}
    if not drop:
        cols["p_id"] = p.id
    for k in ("x", "y", "vx", "vy", "omega", "radius"):
        cols["p_" + k] = getattr(p, k).astype(np.float32)
    ci = c.i.astype(np.int32)
    cols["c_i"] = np.diff(ci, prepend=np.int32(0)).astype(np.int32) if delta else ci
    cols["c_j"] = (c.j - c.i).astype(np.int32) if delta else c.j
    cols["c_fn"] = c.fn.astype(np.float32)
    if not drop:
        cols["c_fn_contact"] = c.fn_contact.astype(np.float32)
    cols["c_fn_bond"] = c.fn_bond.astype(np.float32)
    cols["c_ft"] = c.ft.astype(np.float32)
    cols["c_bonded"] = c.bonded
    return cols


class _Chunk:
    """A message compressed as its MCAP chunk is (``size`` bytes; ``decompress`` it to read)."""

    def __init__(self, data: bytes, codec: str = "zstd"):
        self.data, self.codec, self.size = data, codec, len(data)

    def decompress(self) -> bytes:
        return zstandard.ZstdDecompressor().decompress(self.data) if self.codec == "zstd" else \
            lz4.frame.decompress(self.data)


def bench_options(frames: list[Frame]) -> list[dict]:
    """Bytes per frame, encode ms and decode ms (median) of each format option, same frames."""
    import pyarrow as pa

    options = {
        "v1: float64, every column": lambda f: encode_frame(f, 1),
        "float32": lambda f: _ipc(_step_columns(f, False, False), None),
        "float32, rebuilt columns dropped": lambda f: _ipc(_step_columns(f, True, False), None),
        "  + contact indices as differences": lambda f: _ipc(_step_columns(f, True, True), None),
        "  + lz4": lambda f: _ipc(_step_columns(f, True, True), "lz4"),
        "  + zstd": lambda f: _ipc(_step_columns(f, True, True), "zstd"),
        "v2 = + float32 byte planes, none": lambda f: encode_frame(f, 2, "none"),
        "v2 = + float32 byte planes, lz4 (v2 default)": lambda f: encode_frame(f, 2, "lz4"),
        "v2 = + float32 byte planes, zstd": lambda f: encode_frame(f, 2, "zstd"),
        "v3 whole frames, none": lambda f: encode_frame(f, 3, "none"),
        # as the writer stores it: the message compressed with its chunk (zstd level 3)
        "v3 whole frames + zstd chunk": lambda f: _Chunk(zstandard.compress(encode_frame(f, 3).to_pybytes())),
        "v3 whole frames + lz4 chunk": lambda f: _Chunk(lz4.frame.compress(encode_frame(f, 3).to_pybytes()), "lz4"),
        # every frame a difference from the one before (the writer: 31 of every 32)
        "v3 delta frames + zstd chunk (default)": "delta",
    }
    rows = []
    for name, enc in options.items():
        if enc == "delta":
            def enc(f, prev=None):
                return _Chunk(zstandard.compress(encode_frame(f, 3, previous=prev).to_pybytes()))
            blobs = [enc(f, p) for p, f in zip(frames, frames[1:])]
            last, prev = frames[-1], frames[-2]
            encode = lambda: enc(last, prev)
            dec = lambda b: decode_frame(b.decompress(), "bench", as_read[-2])
            as_read = [decode_frame(encode_frame(f), "bench") for f in frames[-2:]]
        else:
            blobs = [enc(f) for f in frames]
            encode = lambda: enc(frames[-1])
            dec = (lambda b: decode_frame(b.decompress() if isinstance(b, _Chunk) else b, "bench")) if \
                name.startswith("v") else (lambda b: pa.ipc.open_stream(b).read_next_batch())
        full = name.startswith("v")  # our decoder; the steps only unpack the Arrow stream
        rows.append({"option": name, "bytes_per_frame": float(np.mean([b.size for b in blobs])),
                     "encode_ms": _per_call(encode, min(len(frames), 50)) * 1e3,
                     "decode_ms": _per_call(lambda: dec(blobs[-1]), min(len(frames), 50)) * 1e3,
                     "decode": "decode_frame" if full else "arrow only"})
    base = rows[0]["bytes_per_frame"]
    for r in rows:
        r["v1_over_this"] = base / r["bytes_per_frame"]
    return rows


def bench_file(frames: list[Frame], folder: Path, compression: str) -> dict[str, float]:
    path = folder / f"bench-{compression}.mcap"
    times = []
    with LogWriter(path, {"name": "bench"}, "bench", compression=compression) as w:
        for f in frames:
            t0 = time.perf_counter()
            w.write_frame(f)
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for k in range(len(frames)):
            w.write_probe(ProbeSample(t=f.t, vx=1e-4, vy=-1e-4, n=12))
        probe = (time.perf_counter() - t0) / len(frames)
    size = path.stat().st_size
    with open_log(path) as log:
        t0 = time.perf_counter()
        count = sum(1 for _ in log.frames())
        read = (time.perf_counter() - t0) / count
        t0 = time.perf_counter()
        log.frame_at(frames[len(frames) // 2].t)
        seek = time.perf_counter() - t0
    return {f"{compression}_write_frame_ms": statistics.median(times) * 1e3,
            f"{compression}_write_probe_ms": probe * 1e3,
            f"{compression}_read_frame_ms": read * 1e3,
            f"{compression}_frame_at_ms": seek * 1e3,
            f"{compression}_bytes_per_frame": (size - 0) / len(frames)}


def _writer(path: str, n: int, interval: float, times_path: str, version: int = 3) -> None:
    frames = [synthetic_frame(k % 10) for k in range(10)]
    stamps = np.zeros((n, 2))
    # each version as its writers wrote it: chunks zstd for 3, uncompressed before
    with LogWriter(path, {"name": "bench"}, "bench", frame_version=version,
                   compression="zstd" if version == 3 else "none") as w:
        next_at = time.monotonic()
        for k in range(n):
            f = frames[k % 10]
            frame = Frame(index=k, t=1e-3 * k, particles=f.particles, contacts=f.contacts)
            stamps[k, 0] = time.monotonic()
            w.write_frame(frame)
            stamps[k, 1] = time.monotonic()
            next_at += interval
            time.sleep(max(0.0, next_at - time.monotonic()))
    np.save(times_path, stamps)


def bench_follow(folder: Path, n: int, interval: float, version: int = 3) -> dict[str, float]:
    path, stamps_path = folder / f"follow-v{version}.mcap", folder / f"stamps-v{version}.npy"
    proc = subprocess.Popen([sys.executable, __file__, "--writer", str(path), str(n), str(interval),
                             str(stamps_path), str(version)])
    seen = np.full(n, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for record in follow_log(path, wait_timeout=120):
            if isinstance(record, Frame):
                seen[record.index] = time.monotonic()
    if proc.wait() != 0:
        raise SystemExit("writer process failed")
    stamps = np.load(stamps_path)
    after_flush = (seen - stamps[:, 1]) * 1e3
    from_write = (seen - stamps[:, 0]) * 1e3
    v = "" if version == 3 else f"v{version}_"
    return {f"{v}follow_frames": int(np.isfinite(seen).sum()),
            f"{v}follow_latency_ms_median": float(np.median(after_flush)),
            f"{v}follow_latency_ms_p99": float(np.percentile(after_flush, 99)),
            f"{v}follow_latency_from_write_call_ms_median": float(np.median(from_write)),
            f"{v}follow_latency_from_write_call_ms_p99": float(np.percentile(from_write, 99)),
            f"{v}writer_write_frame_ms_median": float(np.median((stamps[:, 1] - stamps[:, 0]) * 1e3))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200, help="frames for the codec/file figures")
    ap.add_argument("--latency-frames", type=int, default=1000)
    ap.add_argument("--interval", type=float, default=0.005, help="s between frames in the follow test")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--real", default=None, help="take the frames of this log (format options only)")
    args = ap.parse_args()
    if args.real:
        with open_log(args.real) as log:
            frames = list(log.frames())[: args.frames]
        rows = bench_options(frames)
        out = {"log": args.real, "frames": len(frames), "particles": len(frames[0].particles),
               "contacts_mean": float(np.mean([len(f.contacts) for f in frames])),
               "load_average_1min": os.getloadavg()[0], "options": rows}
        if args.json:
            print(json.dumps(out))
        else:
            print(f"{args.real}: {len(frames)} frames, {out['particles']} grains, {out['contacts_mean']:.0f} contacts; load {out['load_average_1min']:.2f}")
            for r in rows:
                print(f"  {r['option']:44s} {r['bytes_per_frame'] / 1e3:8.1f} kB  x{r['v1_over_this']:4.2f}  "
                      f"encode {r['encode_ms']:6.3f} ms  decode {r['decode_ms']:6.3f} ms ({r['decode']})")
        return
    frames = [synthetic_frame(k) for k in range(args.frames)]
    result: dict[str, float] = {"particles": N_PARTICLES, "contacts": N_CONTACTS,
                                "load_average_1min": os.getloadavg()[0]}
    result.update(bench_codec(frames))
    result["options"] = bench_options(frames)
    with tempfile.TemporaryDirectory() as tmp:
        for compression in ("zstd", "lz4", "none"):
            result.update(bench_file(frames, Path(tmp), compression))
        result["zstd_over_none_bytes"] = result["zstd_bytes_per_frame"] / result["none_bytes_per_frame"]
        result["zstd_over_none_write"] = result["zstd_write_frame_ms"] / result["none_write_frame_ms"]
        for version in (3, 2, 1):
            result.update(bench_follow(Path(tmp), args.latency_frames, args.interval, version))
    result["cpus"] = os.cpu_count() or 0
    if args.json:
        print(json.dumps(result))
        return
    print(f"frame: {N_PARTICLES} particles, {N_CONTACTS} contacts; Arrow IPC message "
          f"{result['arrow_message_bytes'] / 1e3:.1f} kB")
    print(f"  encode {result['arrow_encode_ms']:.3f} ms   decode {result['arrow_decode_ms']:.3f} ms (median per frame)")
    for c in ("zstd", "lz4", "none"):
        print(f"  {c:>4}: write_frame (encode+flush) {result[f'{c}_write_frame_ms']:.3f} ms, "
              f"read {result[f'{c}_read_frame_ms']:.3f} ms/frame, {result[f'{c}_bytes_per_frame'] / 1e3:.1f} kB/frame, "
              f"probe sample {result[f'{c}_write_probe_ms']:.3f} ms, frame_at {result[f'{c}_frame_at_ms']:.3f} ms")
    print(f"  zstd/none: bytes {result['zstd_over_none_bytes']:.2f}, write time {result['zstd_over_none_write']:.2f}")
    for r in result["options"]:
        print(f"  {r['option']:44s} {r['bytes_per_frame'] / 1e3:8.1f} kB  x{r['v1_over_this']:4.2f}  "
              f"encode {r['encode_ms']:6.3f} ms  decode {r['decode_ms']:6.3f} ms ({r['decode']})")
    print(f"follow ({result['follow_frames']} frames, one every {args.interval * 1e3:g} ms, two processes):")
    print(f"  flush -> yield      median {result['follow_latency_ms_median']:.2f} ms, "
          f"p99 {result['follow_latency_ms_p99']:.2f} ms")
    print(f"  write call -> yield median {result['follow_latency_from_write_call_ms_median']:.2f} ms, "
          f"p99 {result['follow_latency_from_write_call_ms_p99']:.2f} ms")
    for v in (2, 1):
        print(f"  version {v} frames: flush -> yield median {result[f'v{v}_follow_latency_ms_median']:.2f} ms, "
              f"p99 {result[f'v{v}_follow_latency_ms_p99']:.2f} ms")
    print(f"  load {result['load_average_1min']:.2f}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--writer":
        _writer(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), sys.argv[5], int(sys.argv[6]))
    else:
        main()
