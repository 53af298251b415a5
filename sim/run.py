"""The run loop: load the packed pile, press the plate into it, publish frames live.

Time ``t = 0`` is the start of loading. The plate's centre is at ``plate.x`` and its bottom
starts ``plate.start_gap`` above the highest grain under it; it moves down at ``plate.speed``
for ``plate.load_duration`` and then stops (on a compliant loading frame,
``plate.frame_stiffness`` > 0, that is the frame's motion, and the plate follows it through a
spring: the log's plate samples are where the plate is). The engine advances in chunks of
``run.frame_interval``; the time step is the engine's (automatic or ``run.dt``) shortened just
enough that a whole number of steps fills one frame interval, so frames fall exactly on
multiples of the interval. The scenario written into the log carries that time step, so the
log alone reproduces the run.

Published per frame, in this order: the bond breaks of the chunk (time order), the
:class:`~sim.frame.Frame`, a :class:`~sim.frame.ProbeSample`, a :class:`~sim.frame.PlateSample`
and a :class:`~sim.frame.BondCount`. Frame 0 is the pile at rest at ``t = 0`` (the paper's
"natural accumulation" network), so a run of duration T at interval dt has T/dt + 1 frames. The
log ends with a :class:`~sim.frame.RunEnd`: ``"finished"``, or ``"error"`` with the reason when
the integration blew up (then :class:`~sim.engine.BlowUpError` is re-raised) or was interrupted.

Probe E follows the soil by default (``probe_e.mode = "followed"``): its grains are those
within ``probe_e.radius`` of point E *at t = 0*, and every frame publishes their mean velocity;
``mode = "bin"`` publishes the mean over the grains inside that circle in each frame instead
(:func:`probe_sample`). The paper monitors "the slope-top point
E" as a point of the slope (like a surface marker in a model test): a fixed spatial window
would empty, or fill with other grains, once the crest slides, while the same grains' velocity
shows the slide starting and returning to zero when the slid mass comes to rest.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Callable

import numpy as np

from .frame import BondCount, Frame, PlateSample, ProbeSample, RunEnd, near_point
from .scenario import Scenario, ScenarioError


@dataclass(frozen=True)
class RunProgress:
    """Where a run is, for progress displays: simulated s, steps, wall s and derived speeds."""

    t: float
    duration: float
    steps: int
    frames: int
    wall: float
    particles: int

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall if self.wall > 0 else 0.0

    @property
    def sim_seconds_per_s(self) -> float:
        return self.t / self.wall if self.wall > 0 else 0.0

    @property
    def particle_steps_per_s(self) -> float:
        return self.steps_per_s * self.particles


@dataclass(frozen=True)
class RunResult:
    """Summary of a finished run (the log holds everything; these are for reports).

    Times in s, velocities m/s, forces N.
    """

    status: str
    frames: int
    t_end: float
    steps: int
    dt: float
    particles: int
    bonds_initial: int
    bonds_broken_tension: int
    bonds_broken_shear: int
    probe_grains: int
    #: most negative / most positive mean vy of probe E, and when
    probe_min_vy: float
    probe_min_vy_t: float
    probe_max_vy: float
    probe_max_vy_t: float
    plate_max_fy: float
    plate_max_fy_t: float
    wall_s: float
    #: wall time spent in engine.advance vs building and writing the published records
    wall_step_s: float
    wall_output_s: float
    pile_cached: bool

    @property
    def output_overhead(self) -> float:
        """Frame output time as a fraction of stepping time."""
        return self.wall_output_s / self.wall_step_s if self.wall_step_s > 0 else 0.0


def plate_start_y(scenario: Scenario, x: np.ndarray, y: np.ndarray, r: np.ndarray) -> float:
    """Bottom y of the plate at t = 0: ``start_gap`` above the highest grain under it, m.

    A grain is under the plate when its circle reaches into the plate's x span; its highest
    point inside the span is its top if its centre is in the span, else lower on its rim.

    Parameters
    ----------
    x, y, r : (N,) float64, m
        Grain centres and radii.

    Examples
    --------
    >>> import numpy as np
    >>> from sim.scenario import load_scenario
    >>> s = load_scenario("quick")
    >>> x0 = s.plate.x
    >>> h = plate_start_y(s, np.array([x0, x0 + 1.0]), np.array([0.0, 0.5]), np.array([0.001, 0.001]))
    >>> round((h - 0.001 - s.plate.start_gap) * 1e9)
    0
    """
    half = scenario.plate.width / 2
    dx = np.maximum(np.abs(x - scenario.plate.x) - half, 0.0)
    under = dx < r
    if not under.any():
        raise ValueError(f"plate.x = {scenario.plate.x * 1e3:g} mm: no grain under the plate")
    top = y[under] + np.sqrt(r[under] ** 2 - dx[under] ** 2)
    return float(top.max()) + scenario.plate.start_gap


def probe_members(scenario: Scenario, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the grains within ``probe_e.radius`` of point E (centre distance), int64."""
    ex, ey = scenario.probe_e_xy
    members = np.flatnonzero(near_point(x, y, (ex, ey), scenario.probe_e.radius))
    if members.size == 0:
        raise ValueError(
            f"probe_e.radius_mm = {scenario.probe_e.radius * 1e3:g}: no grain within it of E "
            f"({ex * 1e3:.1f}, {ey * 1e3:.1f}) mm")
    return members


def probe_sample(scenario: Scenario, members: np.ndarray, particles, t: float) -> ProbeSample:
    """Probe E's mean velocity at time ``t`` by ``scenario.probe_e.mode`` (m/s).

    ``"followed"``: the mean over ``members`` (the grains near E at t = 0); ``"bin"``: the mean
    over the grains whose centres are within ``probe_e.radius`` of E now (0 and ``n = 0`` when
    the bin is empty).
    """
    if scenario.probe_e.mode == "bin":
        members = near_point(particles.x, particles.y, scenario.probe_e_xy, scenario.probe_e.radius)
    return ProbeSample.mean_of(t, particles, members)


def aligned_dt(dt: float, frame_interval: float) -> tuple[float, int]:
    """The largest step <= ``dt`` that divides ``frame_interval``, and the steps per frame.

    Examples
    --------
    >>> aligned_dt(2.5e-6, 1e-3)
    (2.5e-06, 400)
    >>> dt, n = aligned_dt(2.1e-6, 1e-3)   # 1 ms / 2.1 us = 476.2 steps -> 477
    >>> n, round(dt * 1e6, 4)
    (477, 2.0964)
    """
    n = max(1, math.ceil(frame_interval / dt * (1 - 1e-12)))
    return frame_interval / n, n


#: Default limit of a run's log size, bytes (``sim run --max-log-gb``).
DEFAULT_MAX_LOG_BYTES = 5e9


def check_log_size(scenario: Scenario, max_log_bytes: float | None, particles: int | None = None) -> float:
    """The run's estimated log size, bytes; :class:`ScenarioError` above ``max_log_bytes``."""
    size = scenario.estimated_log_bytes(particles)
    if max_log_bytes is not None and not size <= max_log_bytes:
        frames = scenario.run.duration / scenario.run.frame_interval + 1
        raise ScenarioError(f"the log would take about {size / 1e9:.3g} GB ({frames:.3g} frames at "
                            f"{scenario.run.frame_interval:g} s over {scenario.run.duration:g} s), above the "
                            f"{max_log_bytes / 1e9:g} GB limit: shorten the run, lengthen --frame-interval "
                            "or raise --max-log-gb")
    return size


def run_scenario(scenario: Scenario, out: str | Path | IO[bytes], *, pile=None,
                 progress: Callable[[RunProgress], None] | None = None,
                 code_version: str | None = None, cache_dir: str | Path | None = None,
                 max_log_bytes: float | None = DEFAULT_MAX_LOG_BYTES) -> RunResult:
    """Load (or build) the pile and run the plate loading, writing the log to ``out``.

    Parameters
    ----------
    scenario : Scenario
        Everything about the run (plate position, duration, frame interval, k, dt).
    out : path, ``"-"`` (stdout) or binary file
        Where the MCAP log goes (:class:`sim.log.LogWriter` target).
    pile : PackedPile, optional
        The packed pile; loaded from / built into the cache when not given.
    progress : callable, optional
        Called with a :class:`RunProgress` after every frame.
    code_version : str, optional
        Written into the log; defaults to :func:`sim.packing.code_version`.
    cache_dir : path, optional
        Pile cache folder (see :func:`sim.packing.load_or_build_pile`).
    max_log_bytes : float, optional
        Refuse a run whose log would be larger than this, bytes (estimated before packing
        and again with the packed pile's grain count); None = no limit.

    Returns
    -------
    RunResult

    Raises
    ------
    BlowUpError
        After writing ``RunEnd(status="error")``: the log up to then stays readable.
    ScenarioError
        Before anything is written: the log would exceed ``max_log_bytes``, or the plate
        would cross a grain radius in one time step.
    """
    from .engine import BlowUpError, PlateMotion
    from .log import LogWriter
    from .packing import code_version as current_code_version
    from .packing import load_or_build_pile

    wall0 = time.perf_counter()
    check_log_size(scenario, max_log_bytes)
    if pile is None:
        pile = load_or_build_pile(scenario, cache_dir)
    check_log_size(scenario, max_log_bytes, particles=pile.n_particles)
    engine = pile.engine(scenario)
    dt, steps_per_frame = aligned_dt(engine.dt, scenario.run.frame_interval)
    scenario.check_time_step(dt)
    run_scenario_ = replace(scenario, run=replace(scenario.run, dt=dt))
    if dt != engine.dt:
        engine = pile.engine(run_scenario_)
    n_frames = int(round(scenario.run.duration / scenario.run.frame_interval))

    p0 = engine.particles()
    plate = scenario.plate
    engine.set_plate(PlateMotion(x_center=plate.x, y_bottom0=plate_start_y(scenario, p0.x, p0.y, p0.radius),
                                 width=plate.width, speed=plate.speed, load_duration=plate.load_duration,
                                 frame_stiffness=plate.frame_stiffness, mass=plate.mass,
                                 frame_damping=plate.frame_damping))
    members = probe_members(scenario, p0.x, p0.y)
    bonds_initial = engine.bond_tally()[0]
    stats = _Stats()
    wall_step = wall_out = 0.0
    frames = 0
    steps0 = engine.steps

    with LogWriter(out, run_scenario_.to_dict(), code_version or current_code_version()) as writer:
        def publish(index: int) -> None:
            t = index * scenario.run.frame_interval
            for brk in engine.pop_bond_breaks():
                writer.write_bond_break(brk)
            particles = engine.particles()
            writer.write_frame(Frame(index=index, t=t, particles=particles, contacts=engine.contacts()))
            probe = probe_sample(scenario, members, particles, t)
            writer.write_probe(probe)
            px, py = engine.plate_position()
            fx, fy = engine.plate_force()
            writer.write_plate(PlateSample(t=t, x=px, y=py, fx=fx, fy=fy))
            intact, broken_t, broken_s = engine.bond_tally()
            writer.write_bond_count(BondCount(t=t, intact=intact, broken_tension=broken_t,
                                              broken_shear=broken_s))
            stats.update(probe, fy, broken_t, broken_s)

        try:
            w = time.perf_counter()
            publish(0)
            frames = 1
            wall_out += time.perf_counter() - w
            for index in range(1, n_frames + 1):
                w = time.perf_counter()
                engine.advance(steps_per_frame)
                w2 = time.perf_counter()
                publish(index)
                frames += 1
                w3 = time.perf_counter()
                wall_step += w2 - w
                wall_out += w3 - w2
                if progress is not None:
                    progress(RunProgress(t=index * scenario.run.frame_interval, duration=scenario.run.duration,
                                         steps=engine.steps - steps0, frames=frames,
                                         wall=time.perf_counter() - wall0, particles=len(p0)))
        except BlowUpError as exc:
            writer.finish(RunEnd(t=exc.t, frames=frames, status="error", message=str(exc)))
            raise
        except KeyboardInterrupt:
            writer.finish(RunEnd(t=engine.t, frames=frames, status="error",
                                 message=f"interrupted at t = {engine.t:.6f} s"))
            raise
        writer.finish(RunEnd(t=n_frames * scenario.run.frame_interval, frames=frames, status="finished"))

    return RunResult(
        status="finished", frames=frames, t_end=n_frames * scenario.run.frame_interval,
        steps=engine.steps - steps0, dt=dt, particles=len(p0), bonds_initial=bonds_initial,
        bonds_broken_tension=stats.broken_t, bonds_broken_shear=stats.broken_s,
        probe_grains=int(members.size), probe_min_vy=stats.min_vy, probe_min_vy_t=stats.min_vy_t,
        probe_max_vy=stats.max_vy, probe_max_vy_t=stats.max_vy_t, plate_max_fy=stats.max_fy,
        plate_max_fy_t=stats.max_fy_t, wall_s=time.perf_counter() - wall0, wall_step_s=wall_step,
        wall_output_s=wall_out, pile_cached=bool(pile.facts.get("cached", False)))


class _Stats:
    """Running extremes of the published records, for :class:`RunResult`."""

    def __init__(self) -> None:
        self.min_vy, self.min_vy_t = math.inf, 0.0
        self.max_vy, self.max_vy_t = -math.inf, 0.0
        self.max_fy, self.max_fy_t = -math.inf, 0.0
        self.broken_t = self.broken_s = 0

    def update(self, probe: ProbeSample, fy: float, broken_t: int, broken_s: int) -> None:
        if probe.vy < self.min_vy:
            self.min_vy, self.min_vy_t = probe.vy, probe.t
        if probe.vy > self.max_vy:
            self.max_vy, self.max_vy_t = probe.vy, probe.t
        if fy > self.max_fy:
            self.max_fy, self.max_fy_t = fy, probe.t
        self.broken_t, self.broken_s = broken_t, broken_s
