"""Monitor speed: ms per frame (region II, all five regions, whole pile) against networkx, and
the alarm latency from a frame's flush by a writer process to the monitor's printed line.

Frames are synthetic until real ones are at hand: the paper pile's 1637 grains on a dense
hexagonal lattice with 3487 loaded pairs (:mod:`monitor.synthetic`), 2 % of them missing at
random each frame (debris flicker), so every region's network changes every frame and
nothing is served from the unchanged-region cache: these are from-scratch costs. Each figure
includes the edge extraction from the frame arrays (the default ``persistent`` rule).

Latency: a writer process publishes a crack log at a fixed pace through ``sim.log`` and
stamps when each frame's flush starts writing its chunk (and when the flush returned: a
follower can take the frame in between, and a writer that loses its core to the follower
returns late, which flatters a latency counted from the return); ``slopewatch monitor --follow
--json`` runs as a second process; this script stamps each line as it reads it. The latency
of a frame is from the start of its flush to the monitor's line with region II's metrics for it (the monitor computes the
watched region first and prints an alarm right after that line, before the other regions,
so this is the latency an alarm on that frame would have); the actual alarm's own latency
is reported too. ``--live-log LOG`` publishes the frames of a log the simulator wrote, byte for
byte, at the same pace instead (real forces and contact changes). Where the time goes: the
fetch (flush started -> record handed to the monitor) split into the poll's wait with the read,
the unpacking (decompression, CRC, records) and the frame's decoding; then the monitor's work
to region II's line; and the collector's pauses.

networkx is timed doing the same work (one breadth-first search per node, distances binned,
clustering) on the same frames in the same run; the speed-up is the ratio of the median
per-frame times. The test suite's independent
reference (``monitor.metrics.networkx_metrics``, three all-pairs passes) is timed too, for
information.

Scale (``--scale``, issue 12): the whole pile of a slope 4x, 16x and 64x the paper's grains
(:func:`monitor.synthetic.scaled_pile_frame`) as one region: ms per frame of the sampled
estimator (wall and CPU, median over seeds), and its error against the exact value where the
exact one is still feasible (4x and 16x: every node searched by the same kernel, which the
tests check against igraph; 64x with ``--exact-64``, minutes), with the coverage of its stated
error over the seeds. The paper-size exact path (graph_metrics) is timed at 4x for comparison.

Usage: ``python benchmarks/bench_monitor.py [--json] [--frames N] [--live-frames N] [--pace S] [--live-log LOG]
[--scale [--factors 4,16,64] [--seeds N] [--sources K] [--exact-64]]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np


def _paired_ms(make_monitor, layout, frames, nx_frames: int) -> tuple[float, float, float]:
    """(igraph ms, networkx ms, speed-up) per frame: the monitor processes every frame, then
    networkx does the same work on the last ``nx_frames`` of them (its own edge rule fed every
    frame in order, so the same edges). Medians over frames shrug off load spikes; the
    speed-up is the ratio of the medians. (Interleaving the two frame by frame was tried: the
    networkx work in between evicts igraph's caches and slows it by ~25 %.)"""
    from monitor.network import make_edge_rule

    mon = make_monitor()
    ig_times = []
    for f in frames:
        t0 = time.perf_counter()
        mon.process(f)
        ig_times.append(time.perf_counter() - t0)
    rule = make_edge_rule("persistent")
    nx_times = []
    for k, f in enumerate(frames):
        if k >= len(frames) - nx_frames:
            nx_times.append(_networkx_frame(layout, f, rule))
        else:
            rule.edges(f.contacts)  # keep networkx's persistent rule in step
    ig, nx = float(np.median(ig_times)) * 1e3, float(np.median(nx_times)) * 1e3
    return ig, nx, nx / ig


def _networkx_same_work(n, edges) -> None:
    """The monitor's metric set with networkx, doing the same work igraph does: one BFS from
    every node (distance histogram -> pooled L, efficiency, per-component L) plus clustering."""
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(map(tuple, edges))
    hist: dict[int, int] = {}
    for source in g:
        for _, d in nx.single_source_shortest_path_length(g, source).items():
            hist[d] = hist.get(d, 0) + 1
    comps = list(nx.connected_components(g))
    nx.average_clustering(g)
    return hist, comps


def _networkx_frame(layout, frame, rule, reference: bool = False) -> float:
    """Wall seconds for networkx to do the monitor's work on one frame: edge extraction (its own
    ``rule`` object, fed the same frames in order, so the same edges), region masks, metrics."""
    from monitor.metrics import networkx_metrics

    compute = networkx_metrics if reference else _networkx_same_work
    t0 = time.perf_counter()
    edges = rule.edges(frame.contacts)
    masks = layout.masks(frame.particles.x, frame.particles.y)
    for mask in masks:
        sel = mask[edges[:, 0]] & mask[edges[:, 1]]
        members = np.flatnonzero(mask)
        local = np.full(len(mask), -1)
        local[members] = np.arange(len(members))
        compute(len(members), np.column_stack((local[edges[sel, 0]], local[edges[sel, 1]])))
    return time.perf_counter() - t0


def speed(n_frames: int, nx_frames: int) -> dict:
    from monitor.online import Monitor
    from monitor.regions import Region, RegionLayout, default_regions
    from monitor.synthetic import crack_run
    from sim.frame import Frame
    from sim.scenario import load_scenario

    s = load_scenario("paper")
    frames = [r for r in crack_run(s, frames=n_frames, crack_frame=10**9, seed=0) if isinstance(r, Frame)]
    five = default_regions(s)
    only_ii = RegionLayout((five.regions[1],), "II")
    big = 1.0
    pile = RegionLayout((Region("pile", [[-big, -big], [big, -big], [big, big], [-big, big]]),), "pile")
    runs = {
        # networkx on region II is cheap enough to pair on every frame
        "region_ii": (lambda: Monitor(s, regions=only_ii), only_ii, frames, len(frames)),
        "all_regions": (lambda: Monitor(s, regions=five), five, frames, nx_frames),
        "pile": (lambda: Monitor(s, regions=pile, watch=[("pile", "avg_shortest_path")]), pile,
                 frames[:max(3, len(frames) // 3)], max(1, nx_frames // 3)),
    }
    out = {}
    for name, (make, layout, fs, nx_n) in runs.items():
        ig, nx, ratio = _paired_ms(make, layout, fs, nx_n)
        out[f"ms_per_frame_{name}"] = ig
        out[f"networkx_ms_per_frame_{name}"] = nx
        out["speedup_vs_networkx" if name == "all_regions" else f"speedup_vs_networkx_{name}"] = ratio
    from monitor.network import make_edge_rule

    out["networkx_reference_ms_per_frame_all_regions"] = _networkx_frame(
        five, frames[0], make_edge_rule("persistent"), reference=True) * 1e3
    out.update({
        "grains": int(len(frames[0].particles)),
        "contacts": int(len(frames[0].contacts)),
        "region_ii_grains": int(five.masks(frames[0].particles.x, frames[0].particles.y)[1].sum()),
    })
    return out


def scale(factors: list[int], seeds: int, sources: int | None, exact_64: bool, threads: int = 1) -> dict:
    """Sampled shortest paths on big synthetic piles: ms per frame and error against exact."""
    import igraph as ig

    from monitor import sampled as S
    from monitor.metrics import graph_metrics
    from monitor.synthetic import scaled_pile_frame
    from sim.scenario import load_scenario

    k = sources if sources is not None else S.DEFAULT_SOURCES
    s = load_scenario("paper")
    out = {"sources": k, "threads": threads, "rows": []}
    for f in factors:
        fr = scaled_pile_frame(s, f, seed=0)
        n = len(fr.particles)
        e = np.column_stack((fr.contacts.i, fr.contacts.j)).astype(np.int64)
        xy = np.column_stack((fr.particles.x, fr.particles.y))
        S.sampled_metrics(n, e, k, 0, xy)  # compiled (cached) and warm
        row = {"factor": f, "grains": n, "links": int(len(e)), "load_average_1min": round(os.getloadavg()[0], 2)}
        wall, cpu, res = [], [], []
        for seed in range(seeds):
            t0, c0 = time.perf_counter(), time.process_time()
            r = S.sampled_metrics(n, e, k, seed, xy, threads)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            res.append(r)
        row["sampled_ms_per_frame"] = round(1e3 * float(np.median(wall)), 2)
        row["sampled_cpu_ms_per_frame"] = round(1e3 * float(np.median(cpu)), 2)
        row["searches"] = res[0].sources
        row["stated_error_avg_shortest_path"] = round(float(np.mean([r.errors["avg_shortest_path"] for r in res])), 5)
        row["stated_error_efficiency"] = round(float(np.mean([r.errors["efficiency"] for r in res])), 5)
        if f <= 16 or exact_64:
            ptr, idx, _ = S.csr(n, np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1]))
            _, sizes = S.components(ptr, idx)
            c0 = time.process_time()
            sd, si = S.bfs_sums(ptr, idx, np.arange(n, dtype=np.int64), os.cpu_count())
            row["exact_cpu_s_all_sources"] = round(time.process_time() - c0, 2)
            exact_l = float(sd.sum()) / float(np.sum(sizes * (sizes - 1.0)))
            exact_e = float(si.sum()) / (n * (n - 1.0))
            row["exact_avg_shortest_path"] = exact_l
            for name, ex in (("avg_shortest_path", exact_l), ("efficiency", exact_e)):
                err = np.array([getattr(r.metrics, name) / ex - 1 for r in res])
                stated = np.array([r.errors[name] for r in res])
                row[f"error_rms_{name}"] = round(float(np.sqrt(np.mean(err**2))), 5)
                row[f"error_max_{name}"] = round(float(np.abs(err).max()), 5)
                row[f"stated_error_covers_{name}"] = round(float(np.mean(np.abs(err) <= stated)), 3)
        if f == 4:
            t0 = time.perf_counter()
            graph_metrics(ig.Graph(n=n, edges=e.tolist()))
            row["exact_ms_per_frame"] = round(1e3 * (time.perf_counter() - t0), 1)  # graph_metrics
        out["rows"].append(row)
    return out


#: The live monitor as ``slopewatch monitor LOG --follow --json`` runs it (the same calls), with
#: one of issue 12's latency fixes undone for the variants (a monkeypatch in that process), to
#: attribute the tail. It says "ready" on stderr once imported, before it waits for the file.
_LIVE_MONITOR = """
import gc, json, sys, time
from sim.log import open_records, readers
from monitor import online, sinks
variant, path = sys.argv[1], sys.argv[2]
if variant in ("poll_2ms", "as_before"):
    readers.follow_log.__defaults__ = (0.002, None, None)
class Untouched:  # the collector left as it is
    def __init__(self): pass
    def frame_done(self): pass
    def close(self): pass
if variant in ("gc_on", "as_before"):
    online.LiveCollector = Untouched
if variant not in ("no_warm_up", "as_before"):
    online.prepare_live()  # as slopewatch monitor --follow does before it opens the log
# where a frame's time goes: collector pauses, and per frame the wait+read+decode (fetch) and
# the work up to the watched region's line (to_line), timed around the sink
pauses, marks, handed, written = [], [], {}, {}
gc.callbacks.append(lambda phase, info: pauses.append((phase, time.perf_counter())))
class Timed(sinks.JsonLinesSink):
    def write(self, event):
        super().write(event)
        if event.type == "metrics" and event.region == "II":
            marks.append(("line", event.frame, time.perf_counter()))
            written[event.frame] = time.time()  # the line is on stdout (flushed): printed
real_events = online.Monitor._events
def events(self, record):
    marks.append(("start", getattr(record, "index", None), time.perf_counter()))
    if hasattr(record, "particles"):
        handed[record.index] = time.time()  # the writer's clock: flush -> handed over
    yield from real_events(self, record)
online.Monitor._events = events
# inside the fetch: when a frame's chunk was in hand (read from the file, about to be
# decompressed) and when its frame's decoding began and ended (wall clock, as the writer's)
from sim.log import parser
unpacking, decoding = [None], {}
real_decompress, real_decode_frame = parser.decompress, parser.decode_frame
def decompress(*args):
    unpacking[0] = time.time()
    return real_decompress(*args)
def decode_frame(*args):
    begun = time.time()
    frame = real_decode_frame(*args)
    decoding[frame.index] = (unpacking[0], begun, time.time())
    return frame
parser.decompress, parser.decode_frame = decompress, decode_frame
print("ready", file=sys.stderr, flush=True)
reader, scenario = open_records(path, follow=True)
with reader:
    online.run(reader, online.Monitor(scenario), [Timed(sys.stdout)], lag=online.LagMeter())
gc_ms = [1e3 * (b[1] - a[1]) for a, b in zip(pauses, pauses[1:]) if a[0] == "start" and b[0] == "stop"]
starts = {k: t for kind, k, t in marks if kind == "start"}
work = [1e3 * (t - starts[k]) for kind, k, t in marks if kind == "line" and k in starts]
print(json.dumps({"gc_pauses": len(gc_ms), "gc_pause_ms_max": max(gc_ms, default=0.0),
                  "gc_pause_ms_total": sum(gc_ms), "work_to_line_ms": work, "handed": handed,
                  "written": written, "decoding": decoding}),
      file=sys.stderr, flush=True)
"""
#: The writer process: the synthetic crack run (``crack PATH PACE FRAMES CRACK_FRAME``) or a log
#: the simulator wrote, byte for byte (``replay SOURCE PATH PACE``: real forces and contact
#: changes, which decode differently), one frame per PACE wall seconds. Per frame it prints
#: ``index start end`` on stderr (wall clock): ``start`` just before the frame's chunk is
#: written (after encoding), ``end`` when the flush has returned. A follower can take the frame
#: before ``end`` (and the writer may wait for a core meanwhile: a follower woken by inotify on
#: each write took the writer's core for 2.3 ms a frame, measured), so the latency is measured
#: from ``start``, the moment the frame begins to reach the file.
_WRITER = """
import sys, time
from sim.log import LogWriter, open_log, writer as W
from sim.log.format import FRAME_TOPIC
started = []
write = W._CountingStream.write
def stamped(self, data):
    if started == [None]:  # the first write of a frame's flush: its chunk
        started[0] = time.time()
    return write(self, data)
W._CountingStream.write = stamped
def note(index):
    print(index, f"{started[0]:.6f}", f"{time.time():.6f}", file=sys.stderr, flush=True)
if sys.argv[1] == "crack":
    from monitor.synthetic import write_crack_log
    from sim.scenario import load_scenario
    write_frame = W.LogWriter.write_frame
    def stamped_frame(self, frame):
        started[:] = [None]
        write_frame(self, frame)
    W.LogWriter.write_frame = stamped_frame
    write_crack_log(sys.argv[2], load_scenario("paper"), pace=float(sys.argv[3]), frames=int(sys.argv[4]),
                    crack_frame=int(sys.argv[5]), on_frame=lambda frame, wall: note(frame.index))
else:
    source, path, pace = sys.argv[2], sys.argv[3], float(sys.argv[4])
    with open_log(source) as log, LogWriter(path, log.scenario, log.code_version) as writer:
        frames = 0
        for message in log.raw_messages():
            is_frame = message.topic == FRAME_TOPIC
            if is_frame:
                time.sleep(pace)
                started[:] = [None]
            writer.write_raw(message)
            if is_frame:  # the simulator numbers its frames 0, 1, ...
                note(frames)
                frames += 1
        writer.finish(log.run_end)
"""
LATENCY_VARIANTS = ("now", "poll_2ms", "gc_on", "no_warm_up", "as_before")


def _ms_since(start: dict[int, float], stamps: dict[str, float]) -> np.ndarray:
    """ms from ``start[k]`` to ``stamps[str(k)]`` (wall clock, s; JSON keys are strings) for
    every frame ``k`` in both, in frame order."""
    return np.array([(stamps[str(k)] - start[k]) * 1e3 for k in sorted(start) if str(k) in stamps])


_QUANTILES = {"median": np.median, "p99": lambda v: np.percentile(v, 99), "max": np.max}


def _spread(values: np.ndarray, key: str, quantiles=("median", "p99", "max")) -> dict[str, float]:
    """``{key.format(q): q of values}`` for q in ``quantiles`` (median, p99, max)."""
    return {key.format(q): float(_QUANTILES[q](values)) for q in quantiles}


def latency(frames: int, crack: int, pace: float, variant: str = "now", live_log: str | None = None) -> dict:
    """Flush -> line latencies of a live monitor (see the module docstring); ``live_log``: publish
    that log's frames instead of the synthetic crack run (``frames`` and ``crack`` unused)."""
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "live.mcap"
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        mon = subprocess.Popen([sys.executable, "-c", _LIVE_MONITOR, variant, str(path)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=root, env=env)
        while mon.stderr.readline().strip() not in ("ready", ""):  # imported, warmed up, about to
            pass  # wait for the file (a warning line before it once started the writer too early)
        publish = (["replay", str(Path(live_log).resolve()), str(path), str(pace)] if live_log
                   else ["crack", str(path), str(pace), str(frames), str(crack)])
        writer = subprocess.Popen([sys.executable, "-c", _WRITER, *publish], stderr=subprocess.PIPE, text=True,
                                  cwd=root, env=env)

        def stop_monitor_if_writer_fails() -> None:
            # a writer that dies before its end marker (or before making the file) would leave
            # the monitor following for ever
            if writer.wait() != 0:
                mon.kill()

        threading.Thread(target=stop_monitor_if_writer_fails, daemon=True).start()
        line_at: dict[int, float] = {}
        alarm_frame = alarm_at = None
        for line in mon.stdout:
            now = time.time()
            event = json.loads(line)
            if event["type"] == "metrics" and event["region"] == "II":
                line_at[event["frame"]] = now
            elif event["type"] == "alarm":
                alarm_frame = event["detected_frame"]
                alarm_at = now
            elif event["type"] == "lag":
                print(f"monitor reported lag: {event}", file=sys.stderr)
        mon.wait(timeout=60)
        if writer.wait(timeout=60) != 0:
            raise RuntimeError(f"the writer process failed:\n{writer.stderr.read()}")
        inside = json.loads(mon.stderr.read().strip().splitlines()[-1])
        flushed, returned = {}, {}  # frame -> wall time its chunk's write began / its flush returned
        for line in writer.stderr:
            k, w, r = line.split()
            flushed[int(k)], returned[int(k)] = float(w), float(r)
        writer.wait(timeout=60)
    lat = np.array([(line_at[k] - flushed[k]) * 1e3 for k in sorted(flushed) if k in line_at])
    work = np.array(inside["work_to_line_ms"])
    # flush -> record handed to the monitor: poll wait, read, parse, decode (and scheduling)
    fetch = _ms_since(flushed, inside["handed"])
    # flush -> the line printed (written and flushed to stdout by the monitor); ``lat`` adds the
    # hop through the pipe to this process and its wake-up, which a terminal or a log shipper
    # reading the monitor's output adds in its own way
    printed = _ms_since(flushed, inside["written"])
    # the fetch in three: flush started -> chunk in hand (the poll's wait and the read), -> the
    # frame's decoding begins (decompression, CRC, records), -> decoded
    stages = 1e3 * np.diff([[flushed[k], *inside["decoding"][str(k)]] for k in sorted(flushed)
                            if str(k) in inside["decoding"]], axis=1)
    # the same from the flush's return (as this benchmark measured it before), for comparison
    after_return = _ms_since(returned, inside["written"])
    flush_ms = np.array([(returned[k] - flushed[k]) * 1e3 for k in sorted(flushed)])
    return {
        **_spread(printed, "printed_latency_{}_ms"),
        **_spread(after_return, "printed_after_flush_returned_{}_ms"),
        **_spread(flush_ms, "writer_flush_ms_{}", ("median", "p99")),
        **_spread(fetch, "fetch_ms_{}"),
        **{k: v for j, name in enumerate(("wait_read", "unpack", "decode"))
           for k, v in _spread(stages[:, j], name + "_ms_{}", ("median", "p99")).items()},
        "variant": variant,
        # inside the monitor: record handed over -> region II's line written (decode excluded)
        **_spread(work, "work_to_line_ms_{}"),
        "gc_pauses": inside["gc_pauses"], "gc_pause_ms_max": inside["gc_pause_ms_max"],
        "alarm_latency_first_frame_ms": float(lat[0]),
        **_spread(lat, "alarm_latency_{}_ms"),
        "alarm_latency_this_alarm_ms": (float((alarm_at - flushed[alarm_frame]) * 1e3)
                                        if alarm_frame is not None else None),
        "live_frames": int(len(lat)),
        "live_log": live_log,
        "live_pace_s": pace,
    }


def false_alarms(samples: int = 100_000, seed: int = 20261213) -> dict:
    """Alarms of the default JumpDetector per 100k samples of noise with no jump (restarted
    after each alarm), with the default relative floor (noise 1 % of the level) and without
    it (unit noise, the robust-sigma rule alone)."""
    from monitor.detectors import JumpDetector

    rng = np.random.default_rng(seed)

    def ar1(phi):
        e = rng.standard_normal(samples) * np.sqrt(1 - phi**2)
        x = np.empty(samples)
        x[0] = rng.standard_normal()
        for k in range(1, samples):
            x[k] = phi * x[k - 1] + e[k]
        return x

    noises = {"gaussian": rng.standard_normal(samples), "student_t3": rng.standard_t(3, samples),
              "ar1_0.9": ar1(0.9)}

    def count(series, **kw):
        n, det = 0, JumpDetector(**kw)
        for k, v in enumerate(series):
            det.update(k * 1e-3, v)
            if det.alarm is not None:
                n, det = n + 1, JumpDetector(**kw)
        return n * 100_000 / samples

    out = {}
    for name, x in noises.items():
        out[f"false_alarms_per_100k_{name}_1pct"] = count(10 + 0.1 * x)
        out[f"false_alarms_per_100k_{name}_no_floor"] = count(10 + x, min_relative_scale=0.0)
    # quiet runs: a fresh detector on each of 1000 runs of 200 samples (warm-up included)
    runs, length = 1000, 200
    gens = {"gaussian": lambda: rng.standard_normal(length), "student_t3": lambda: rng.standard_t(3, length)}
    for name, gen in gens.items():
        series = [gen() for _ in range(runs)]
        for label, scale, floor in (("1pct", 0.1, 0.01), ("no_floor", 1.0, 0.0)):
            hits = 0
            for x in series:
                det = JumpDetector(min_relative_scale=floor)
                for k, v in enumerate(10 + scale * x):
                    det.update(k * 1e-3, v)
                hits += det.alarm is not None
            out[f"quiet_runs_with_alarm_{name}_{label}"] = hits / runs
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--frames", type=int, default=30, help="frames for the igraph timings")
    ap.add_argument("--nx-frames", type=int, default=3, help="frames for the networkx timings")
    ap.add_argument("--live-frames", type=int, default=200)
    ap.add_argument("--pace", type=float, default=0.05, help="writer's wall seconds per frame")
    ap.add_argument("--no-false-alarms", action="store_true", help="skip the detector noise runs")
    ap.add_argument("--scale", action="store_true", help="only the big-slope figures (sampled shortest paths)")
    ap.add_argument("--factors", default="4,16,64")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--sources", type=int, default=None)
    ap.add_argument("--exact-64", action="store_true", help="also the exact value at 64x (minutes)")
    ap.add_argument("--threads", type=int, default=1, help="--scale: threads for the sampled searches")
    ap.add_argument("--latency-only", action="store_true", help="only the live alarm latency")
    ap.add_argument("--live-log", default=None, help="latency: publish this simulator log's frames "
                                                     "instead of the synthetic crack run")
    ap.add_argument("--latency-variants", nargs="?", const=",".join(LATENCY_VARIANTS), default=None,
                    help="with --latency-only: also each latency fix undone in turn, same run "
                         f"(optionally the comma-separated order; default {','.join(LATENCY_VARIANTS)})")
    args = ap.parse_args()
    if args.latency_only:
        rows = []
        for variant in (args.latency_variants.split(",") if args.latency_variants else ("now",)):
            load = os.getloadavg()[0]
            rows.append({"load_average_1min": round(load, 2),
                         **latency(args.live_frames, args.live_frames * 2 // 3, args.pace, variant,
                                   args.live_log)})
            print(json.dumps(rows[-1]), flush=True)
        return
    if args.scale:
        result = scale([int(f) for f in args.factors.split(",")], args.seeds, args.sources, args.exact_64,
                       args.threads)
        result["cpu_count"] = os.cpu_count()
        print(json.dumps(result) if args.json else "\n".join(json.dumps(r) for r in result["rows"]))
        return
    result = speed(args.frames, args.nx_frames)
    result.update(latency(args.live_frames, args.live_frames * 2 // 3, args.pace, live_log=args.live_log))
    if not args.no_false_alarms:
        result.update(false_alarms())
    result["cpu_count"] = os.cpu_count()
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:40s} {v:.3f}" if isinstance(v, float) else f"{k:40s} {v}")


if __name__ == "__main__":
    main()
