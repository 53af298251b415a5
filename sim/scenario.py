"""Scenarios: every parameter of a slope-loading run, SI (read from TOML by :mod:`sim.scenario_toml`).

A scenario file uses millimetres and engineering units in its key names (``width_mm``,
``shear_modulus_mpa``, ``normal_stiffness_gn_m3``); :func:`load_scenario` converts them to the
SI dataclasses below, which is all the rest of slopewatch sees. ``Scenario.to_dict()`` is the
SI form written into every log, and :meth:`Scenario.from_dict` reads it back, so a log alone
reproduces its run.

Coordinates: the model box is ``box.width`` x ``box.height`` with the origin at its centre
(x to the right, y up, as in the paper's Fig. 1). The floor is at ``y = -height/2`` and the
left and right walls at ``x = -+width/2``. The pile has a flat top from the left wall to the
crest at ``x = pile.crest_x``, then a face falling to the right at ``pile.slope_angle``.

This module is pure Python (no numba) so the monitor can read scenarios from logs quickly.

Examples
--------
>>> from sim.scenario import load_scenario
>>> s = load_scenario("quick")
>>> s.name
'quick'
>>> s.with_overrides(seed=7, plate_position="A").seed
7
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field, fields, replace
from typing import Any, Iterator



#: The paper's four plate positions (section 3.1), x of the plate centre in mm.
PAPER_PLATE_POSITIONS_MM = {"A": -52.5, "B": -62.5, "C": -72.5, "D": -82.5}

#: how probe E picks its grains (see :class:`ProbeE`)
PROBE_E_MODES = ("followed", "bin")


class ScenarioError(ValueError):
    """A scenario file or value is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class Box:
    """The model box, m. Walls: left, right and floor (the top is open)."""

    width: float = 0.200
    height: float = 0.120

    @property
    def x_min(self) -> float:
        return -self.width / 2

    @property
    def x_max(self) -> float:
        return self.width / 2

    @property
    def y_floor(self) -> float:
        return -self.height / 2


@dataclass(frozen=True)
class Pile:
    """Shape and grains of the slope pile, m and degrees."""

    particle_diameter: float = 0.003
    #: relative spread of diameters (uniform in d*(1 +- spread)); 0 = the paper's uniform grains
    diameter_spread: float = 0.0
    #: height of the flat top above the floor, m
    height: float = 0.100
    #: x of the crest (where the flat top meets the slope face), m
    crest_x: float = -0.040
    #: angle of the slope face to the horizontal, degrees
    slope_angle_deg: float = 55.0
    #: grains within this distance of a wall are fixed ("fixed end constraints"), m; 0 = none
    fixed_boundary: float = 0.0
    #: pairs closer than this gap are bonded at the bond time (EDEM's contact radius), m
    bond_gap: float = 0.0001


@dataclass(frozen=True)
class Material:
    """Grain material (paper Tab. 1) and contact law parameters."""

    density: float = 2000.0  # kg/m^3
    shear_modulus: float = 469e6  # Pa
    poisson_ratio: float = 0.35
    friction: float = 0.5  # static (Coulomb) friction coefficient, grain-grain
    rolling_friction: float = 0.001  # rolling friction coefficient (dimensionless)
    #: coefficient of restitution for the Hertz-Mindlin damping (Tsuji et al. 1992); the paper
    #: gives none
    restitution: float = 0.4
    wall_friction: float = 0.5  # grain-wall and grain-plate friction coefficient


@dataclass(frozen=True)
class Bond:
    """Parallel bonds of the bonded-particle model (paper Tab. 2, eqs. 1-8), SI.

    ``normal_stiffness`` and ``tangential_stiffness`` are per unit area (N/m^3); strengths are
    stresses (Pa). ``stiffness_scale`` and ``strength_scale`` multiply them (1 = as printed in
    Tab. 2); a scenario that scales the bonds says why in its comments.
    """

    normal_stiffness: float = 1670e9  # N/m^3
    tangential_stiffness: float = 667e9  # N/m^3
    normal_strength: float = 36e6  # Pa (tension + bending)
    shear_strength: float = 24e6  # Pa
    radius: float = 0.0008  # m
    stiffness_scale: float = 1.0
    strength_scale: float = 1.0
    #: critical-damping ratio of the bond springs (0 = none)
    damping: float = 0.0
    #: post-peak softening s: the force falls linearly to zero at (1 + s) x the stretch at the
    #: strength (0 = brittle, EDEM's Bonding V2; see :mod:`sim.kernels.bond`)
    softening: float = 0.0

    @property
    def area(self) -> float:
        """A = pi R_B^2 (eq. 5), m^2."""
        return math.pi * self.radius**2

    @property
    def polar_moment(self) -> float:
        """J = pi R_B^4 / 2 (eq. 6), m^4."""
        return math.pi * self.radius**4 / 2


@dataclass(frozen=True)
class Plate:
    """The rigid metal plate pressing down on the pile top."""

    #: named position (A-D, from ``positions``) or None when ``x`` is given directly
    position: str | None = "B"
    #: x of the plate centre, m (set from ``position`` when that is given)
    x: float = PAPER_PLATE_POSITIONS_MM["B"] * 1e-3
    width: float = 0.010  # m
    speed: float = 0.005  # m/s, downward
    #: the plate moves down for this long from t = 0, then stops, s
    load_duration: float = 1.0
    #: gap between the plate and the highest grain below it at t = 0, m
    start_gap: float = 0.0002
    #: stiffness of the loading frame between the prescribed motion (``speed`` for
    #: ``load_duration``: the crosshead's) and the plate, N/m. 0 = rigid: the plate moves
    #: exactly as prescribed (displacement control). > 0: the plate is pressed down through
    #: a spring (and a dashpot, ``frame_damping``), so the force it exerts is what the spring
    #: holds and the plate follows the soil when the soil gives way, as a load does
    frame_stiffness: float = 0.0
    #: the plate's mass, kg (moves on a compliant frame only); steel, 10 x 10 mm, one grain
    #: diameter (3 mm) deep as the model's slice of spheres: 2.4 g
    mass: float = 0.0024
    #: critical-damping ratio of the plate on the frame spring (c = 2 zeta sqrt(k M))
    frame_damping: float = 1.0
    positions: dict[str, float] = field(
        default_factory=lambda: {k: v * 1e-3 for k, v in PAPER_PLATE_POSITIONS_MM.items()}
    )


@dataclass(frozen=True)
class ProbeE:
    """Monitoring point E at the crest: the mean velocity of grains within ``radius`` of it.

    ``mode`` says which grains: ``"followed"`` -- those within ``radius`` of E at t = 0,
    followed through the run (a surface marker in a model test); ``"bin"`` -- those whose
    centres are within ``radius`` of E in each frame (a fixed measuring bin, as EDEM Analyst's
    bins and EDEMpy's binned properties average the particles inside a bin at each saved
    step; an empty bin reads 0). Replay computes both from the frames; ``mode`` decides which
    one the simulator publishes on ``/probe_e``.
    """

    #: position of E, m; None = at the crest on the pile surface
    x: float | None = None
    y: float | None = None
    radius: float = 0.006
    mode: str = "followed"


@dataclass(frozen=True)
class Packing:
    """How the naturally settled, bonded pile is made (see :mod:`sim.packing`)."""

    #: settling under gravity before carving/bonding, s
    settle_time: float = 0.3
    #: settling after bonding until at rest, s
    rest_time: float = 0.1
    #: the pile counts as at rest when the mean grain speed falls below this, m/s
    rest_speed: float = 1e-4


@dataclass(frozen=True)
class Run:
    """Time integration and output."""

    duration: float = 1.2  # s of loading simulated
    frame_interval: float = 0.001  # s between published frames
    #: time step, s; 0 = automatic from the Hertz (Rayleigh) and bond limits times dt_safety
    dt: float = 0.0
    dt_safety: float = 0.2
    gravity: float = 9.81  # m/s^2, downward


@dataclass(frozen=True)
class Scenario:
    """Every parameter of one run, SI. Build with :func:`load_scenario`."""

    name: str = "paper"
    seed: int = 1
    #: strength-reduction factor k (eqs. 13-14): divides the tangential bond strength and
    #: tan(friction angle); the normal bond strength is unchanged unless
    #: ``strength_reduction_normal``
    strength_reduction: float = 1.0
    #: k also divides the rolling-friction coefficient. Off by default (the paper's eqs. 13-14
    #: reduce c and tan(phi) only). A scenario whose rolling resistance stands in for grain shape
    #: and interlocking (quasi-2D discs, rolling friction >> Tab. 1's 0.001) turns it on: that
    #: resistance is then part of the soil's friction angle, which the reduction weakens
    strength_reduction_rolling: bool = False
    #: k also divides the bonds' normal (tension + bending) strength. Off by default (eq. 13
    #: reduces c, which the paper maps to the tangential bond strength). On, every strength of
    #: the bond is reduced, as DEM strength-reduction studies of bonded models usually do
    #: (parallel-bond tensile and cohesive strength and friction together): a bonded slope
    #: whose tensile bonds alone hold it then fails at a finite k
    strength_reduction_normal: bool = False
    box: Box = field(default_factory=Box)
    pile: Pile = field(default_factory=Pile)
    material: Material = field(default_factory=Material)
    bond: Bond = field(default_factory=Bond)
    plate: Plate = field(default_factory=Plate)
    probe_e: ProbeE = field(default_factory=ProbeE)
    packing: Packing = field(default_factory=Packing)
    run: Run = field(default_factory=Run)

    # --- derived geometry -------------------------------------------------------------
    @property
    def pile_top_y(self) -> float:
        """y of the pile's flat top, m."""
        return self.box.y_floor + self.pile.height

    @property
    def toe_x(self) -> float:
        """x where the slope face meets the floor, m."""
        return self.pile.crest_x + self.pile.height / math.tan(math.radians(self.pile.slope_angle_deg))

    @property
    def probe_e_xy(self) -> tuple[float, float]:
        """Point E, m: given, or the crest on the pile surface (one grain radius below)."""
        x = self.probe_e.x if self.probe_e.x is not None else self.pile.crest_x
        y = self.probe_e.y if self.probe_e.y is not None else self.pile_top_y - self.pile.particle_diameter / 2
        return (x, y)

    def surface_y(self, x: float) -> float:
        """y of the pile's designed surface above x, m (flat top, then the face)."""
        if x <= self.pile.crest_x:
            return self.pile_top_y
        drop = (x - self.pile.crest_x) * math.tan(math.radians(self.pile.slope_angle_deg))
        return max(self.box.y_floor, self.pile_top_y - drop)

    # --- effective strengths after strength reduction (eqs. 13-14) ---------------------
    @property
    def effective_friction(self) -> float:
        """tan(phi_k) = tan(phi) / k for grain-grain friction."""
        return self.material.friction / self.strength_reduction

    @property
    def effective_rolling_friction(self) -> float:
        """Rolling-friction coefficient after the reduction: mu_r / k when
        :attr:`strength_reduction_rolling`, else mu_r."""
        k = self.strength_reduction if self.strength_reduction_rolling else 1.0
        return self.material.rolling_friction / k

    @property
    def effective_shear_strength(self) -> float:
        """c_k = c / k for the tangential bond strength, Pa (scaled)."""
        return self.bond.shear_strength * self.bond.strength_scale / self.strength_reduction

    @property
    def effective_normal_strength(self) -> float:
        """Normal bond strength, Pa (scaled): sigma / k when :attr:`strength_reduction_normal`,
        else sigma (not reduced, as eqs. 13-14)."""
        k = self.strength_reduction if self.strength_reduction_normal else 1.0
        return self.bond.normal_strength * self.bond.strength_scale / k

    # --- (de)serialisation ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """SI dict of every parameter (JSON-able), as written into the log."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "scenario") -> "Scenario":
        """Inverse of :meth:`to_dict`, validated like a TOML scenario.

        Every section and every field must be there (a log's writer writes them all), with
        the right types and finite numbers, except the fields added after logs were first
        written (:data:`_ADDED_LATER`), which an older log lacks and which then take the value
        that reproduces the model it ran; keys this version does not know are ignored
        (newer logs). Raises :class:`ScenarioError` naming ``source`` and the key.
        """
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: the scenario is not a JSON object")
        kwargs: dict[str, Any] = {}
        for f in fields(cls):
            if f.name == "name" and f.name not in data:
                continue  # a name is only a label
            if f.name not in data and f.name not in _TOP_ADDED_LATER:
                raise ScenarioError(f"{source}: the scenario has no {f.name!r}")
            value = data.get(f.name, _TOP_ADDED_LATER.get(f.name))
            sub = _SECTIONS.get(f.name)
            if sub is None:
                kwargs[f.name] = _from_json(value, f, f"{source}: {f.name}")
                continue
            if not isinstance(value, dict):
                raise ScenarioError(f"{source}: scenario section {f.name!r} is not an object")
            value = {**_ADDED_LATER.get(f.name, {}), **value}
            missing = [g.name for g in fields(sub) if g.name not in value]
            if missing:
                raise ScenarioError(f"{source}: scenario section {f.name!r} lacks {', '.join(missing)}")
            kwargs[f.name] = sub(**{g.name: _from_json(value[g.name], g, f"{source}: {f.name}.{g.name}")
                                    for g in fields(sub)})
        scenario = cls(**kwargs)
        scenario.validate(source)
        return scenario

    def with_overrides(
        self,
        *,
        seed: int | None = None,
        plate_position: str | None = None,
        plate_x: float | None = None,
        strength_reduction: float | None = None,
        duration: float | None = None,
        frame_interval: float | None = None,
        dt: float | None = None,
    ) -> "Scenario":
        """A copy with the usual run options changed (CLI ``--seed``, ``--plate``, ...).

        ``plate_position`` is a named position (``"A"``-``"D"``, any case); ``plate_x`` the
        plate centre x in m (give one of them; :func:`plate_override` reads the CLI's
        ``A|B|C|D|X_MM`` text). ``dt`` is the time step in s (0 = automatic).
        """
        s = self
        if seed is not None:
            s = replace(s, seed=int(seed))
        if strength_reduction is not None:
            s = replace(s, strength_reduction=float(strength_reduction))
        if plate_position is not None and plate_x is not None:
            raise ScenarioError("give plate_position (a name) or plate_x (m), not both")
        if plate_position is not None:
            s = replace(s, plate=_name_plate(s.plate, plate_position, "plate position"))
        if plate_x is not None:
            s = replace(s, plate=replace(s.plate, position=None, x=float(plate_x)))
        if duration is not None or frame_interval is not None or dt is not None:
            s = replace(
                s,
                run=replace(
                    s.run,
                    duration=s.run.duration if duration is None else float(duration),
                    frame_interval=s.run.frame_interval if frame_interval is None else float(frame_interval),
                    dt=s.run.dt if dt is None else float(dt),
                ),
            )
        s.validate()
        return s

    def validate(self, source: str = "scenario") -> None:
        """Raise :class:`ScenarioError` naming the first bad value."""
        checks: list[tuple[str, bool, str]] = [
            ("box.width", self.box.width > 0, "must be > 0"),
            ("box.height", self.box.height > 0, "must be > 0"),
            ("pile.particle_diameter", 0 < self.pile.particle_diameter < self.box.width / 4, "must be > 0 and small against the box"),
            ("pile.diameter_spread", 0 <= self.pile.diameter_spread < 0.5, "must be in [0, 0.5)"),
            ("pile.height", 0 < self.pile.height < self.box.height, "must be > 0 and below the box top"),
            ("pile.crest_x", self.box.x_min < self.pile.crest_x < self.box.x_max, "must lie inside the box"),
            ("pile.slope_angle_deg", 0 < self.pile.slope_angle_deg <= 90, "must be in (0, 90]"),
            ("pile.fixed_boundary", self.pile.fixed_boundary >= 0, "must be >= 0"),
            ("pile.bond_gap", self.pile.bond_gap >= 0, "must be >= 0"),
            ("material.density", self.material.density > 0, "must be > 0"),
            ("material.shear_modulus", self.material.shear_modulus > 0, "must be > 0"),
            ("material.poisson_ratio", -1 < self.material.poisson_ratio < 0.5, "must be in (-1, 0.5)"),
            ("material.friction", self.material.friction >= 0, "must be >= 0"),
            ("material.rolling_friction", self.material.rolling_friction >= 0, "must be >= 0"),
            ("material.restitution", 0 < self.material.restitution <= 1, "must be in (0, 1]"),
            ("material.wall_friction", self.material.wall_friction >= 0, "must be >= 0"),
            ("bond.normal_stiffness", self.bond.normal_stiffness >= 0, "must be >= 0"),
            ("bond.tangential_stiffness", self.bond.tangential_stiffness >= 0, "must be >= 0"),
            ("bond.normal_strength", self.bond.normal_strength > 0, "must be > 0"),
            ("bond.shear_strength", self.bond.shear_strength > 0, "must be > 0"),
            ("bond.radius", 0 < self.bond.radius <= self.pile.particle_diameter / 2, "must be > 0 and at most the grain radius"),
            ("bond.stiffness_scale", self.bond.stiffness_scale > 0, "must be > 0"),
            ("bond.strength_scale", self.bond.strength_scale > 0, "must be > 0"),
            ("bond.damping", self.bond.damping >= 0, "must be >= 0"),
            ("bond.softening", 0 <= self.bond.softening <= 100, "must be in [0, 100] (0 = brittle)"),
            ("plate.x", self.box.x_min < self.plate.x < self.box.x_max, "must lie inside the box"),
            ("plate.width", 0 < self.plate.width < self.box.width, "must be > 0 and less than the box width"),
            ("plate.speed", self.plate.speed >= 0, "must be >= 0"),
            ("plate.load_duration", self.plate.load_duration >= 0, "must be >= 0"),
            ("plate.start_gap", self.plate.start_gap >= 0, "must be >= 0"),
            ("plate.frame_stiffness", self.plate.frame_stiffness >= 0, "must be >= 0 (0 = a rigid frame)"),
            ("plate.mass", self.plate.mass > 0, "must be > 0"),
            ("plate.frame_damping", self.plate.frame_damping >= 0, "must be >= 0"),
            ("probe_e.radius", self.probe_e.radius > 0, "must be > 0"),
            ("probe_e.mode", self.probe_e.mode in PROBE_E_MODES, f"must be one of {', '.join(PROBE_E_MODES)}"),
            ("packing.settle_time", self.packing.settle_time >= 0, "must be >= 0"),
            ("packing.rest_time", self.packing.rest_time >= 0, "must be >= 0"),
            ("packing.rest_speed", self.packing.rest_speed > 0, "must be > 0"),
            ("run.duration", self.run.duration > 0, "must be > 0"),
            ("run.frame_interval", 0 < self.run.frame_interval <= self.run.duration, "must be > 0 and at most the duration"),
            ("run.dt", self.run.dt >= 0, "must be >= 0 (0 = automatic)"),
            ("run.dt_safety", 0 < self.run.dt_safety <= 1, "must be in (0, 1]"),
            ("run.gravity", self.run.gravity >= 0, "must be >= 0"),
            ("strength_reduction", self.strength_reduction > 0, "must be > 0"),
            ("seed", 0 <= self.seed < 2**32, "must be in [0, 2**32)"),
        ]
        for name, value in _numbers(self):
            if not math.isfinite(value):
                raise ScenarioError(f"{source}: {name} must be a finite number, got {value!r}")
        if not isinstance(self.name, str) or not _SAFE_NAME.fullmatch(self.name):
            raise ScenarioError(f"{source}: name {self.name!r} must be 1-64 letters, digits, '.', '_' or '-', "
                                "starting with a letter or digit (it names cache files)")
        for key in self.plate.positions:
            if not isinstance(key, str) or not _SAFE_POSITION.fullmatch(key):
                raise ScenarioError(f"{source}: plate position name {key!r} must be 1-16 letters, digits, "
                                    "'_' or '-' (it names cache files)")
        if self.plate.position is not None and not (isinstance(self.plate.position, str)
                                                    and _SAFE_POSITION.fullmatch(self.plate.position)):
            raise ScenarioError(f"{source}: plate.position {self.plate.position!r} must be 1-16 letters, "
                                "digits, '_' or '-' (it names cache files)")
        for name, ok, why in checks:
            if not ok or (isinstance(ok, float) and math.isnan(ok)):
                raise ScenarioError(f"{source}: {name} {why}")
        if self.run.dt > 0:
            self.check_time_step(self.run.dt, source)

    def check_time_step(self, dt: float, source: str = "scenario") -> None:
        """Refuse a time step ``dt`` (s) the run cannot use.

        A plate that moves a grain radius or more in one step passes through the grains
        between two contact checks and loads nothing (a speed of 1e9 mm/s ran with no force
        on the plate); below :data:`MIN_DT` or above :data:`MAX_STEPS` steps the run would
        overflow or not end in any useful time.
        """
        if not dt >= MIN_DT:
            raise ScenarioError(f"{source}: run.dt = {dt:g} s is below {MIN_DT:g} s")
        steps = self.run.duration / dt
        if steps > MAX_STEPS:
            raise ScenarioError(f"{source}: run.duration {self.run.duration:g} s at dt {dt:.3g} s is {steps:.3g} "
                                f"time steps, more than {MAX_STEPS:.0e}: shorten the run or lengthen dt")
        step = self.plate.speed * dt
        radius = self.pile.particle_diameter * (1 - self.pile.diameter_spread) / 2
        if step >= radius:
            raise ScenarioError(f"{source}: plate.speed = {self.plate.speed * 1e3:g} mm/s moves the plate "
                                f"{step * 1e3:.3g} mm per time step of {dt:.3g} s, at least a grain radius "
                                f"({radius * 1e3:.3g} mm): it would pass through the grains")

    def estimated_log_bytes(self, particles: int | None = None) -> float:
        """About how many bytes a run's frame log takes (before it runs), bytes.

        ``particles`` defaults to an estimate from the pile's area (0.8 packing fraction).
        A version-1 frame holds 52 bytes per grain and 41 per contact (about 2.5 per grain in
        a bonded 2-D pile), plus about 1.5 kB of Arrow framing and scalar channels; the
        writer's format (version 3) takes :data:`LOG_SIZE_FACTOR` of that with whole frames
        only, and less with its difference frames (docs/log-format.md), so this errs high.
        """
        if particles is None:
            r = self.pile.particle_diameter / 2
            flat = self.pile.crest_x - self.box.x_min
            run_out = min(self.toe_x, self.box.x_max) - self.pile.crest_x
            area = self.pile.height * (flat + run_out / 2)
            particles = int(0.8 * max(area, 0.0) / (math.pi * r * r))
        frames = self.run.duration / self.run.frame_interval + 1
        return LOG_SIZE_FACTOR * frames * (52 * particles + 41 * 2.5 * particles + 1500)


#: A format-3 log of whole frames against format 1, measured on a paper run (1001 frames of
#: 1194 grains): 48.03 MB / 161.83 MB; with its difference frames it took 38.33 MB
LOG_SIZE_FACTOR = 0.30


#: fields an older log's scenario may lack, with the value that reproduces the model it ran
_ADDED_LATER: dict[str, dict[str, Any]] = {"probe_e": {"mode": "followed"}, "bond": {"softening": 0.0},
                                           # rigid, as every plate before compliant frames (its
                                           # mass and damping then do nothing: the defaults)
                                           "plate": {"frame_stiffness": 0.0, "mass": Plate.mass,
                                                     "frame_damping": Plate.frame_damping}}
_TOP_ADDED_LATER: dict[str, Any] = {"strength_reduction_rolling": False, "strength_reduction_normal": False}

_SECTIONS = {"box": Box, "pile": Pile, "material": Material, "bond": Bond, "plate": Plate,
             "probe_e": ProbeE, "packing": Packing, "run": Run}

#: Scenario names and plate position names go into cache file names: no path separators,
#: no leading dot.
_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
_SAFE_POSITION = re.compile(r"[A-Za-z0-9_-]{1,16}")
#: Smallest time step, s: far below any stable step of mm grains (about 1e-6 s), and above
#: what overflows the engine's speed limit.
MIN_DT = 1e-12
#: Most time steps one run may take (the paper's run takes about 2e6).
MAX_STEPS = 1e9
#: Sections a scenario file must have: where the pile is, what loads it and for how long. The
#: others (material, bond, probe_e, packing) default to the paper's Tab. 1-2 values.
REQUIRED_SECTIONS = ("box", "pile", "plate", "run")


def _numbers(scenario: "Scenario") -> Iterator[tuple[str, float]]:
    """(dotted name, value) of every number of a scenario (positions included)."""
    for f in fields(scenario):
        value = getattr(scenario, f.name)
        if f.name in _SECTIONS:
            for g in fields(value):
                v = getattr(value, g.name)
                if isinstance(v, dict):
                    yield from ((f"{f.name}.{g.name}.{k}", x) for k, x in v.items())
                elif isinstance(v, (int, float)) and not isinstance(v, bool):
                    yield f"{f.name}.{g.name}", v
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield f.name, value


def _from_json(value: Any, f: dataclasses.Field, where: str) -> Any:
    """One field of a scenario dict, type-checked against its dataclass annotation."""
    kind = str(f.type)
    if value is None and "None" in kind:
        return None
    if kind.startswith("dict"):
        if not isinstance(value, dict) or not value:
            raise ScenarioError(f"{where} must be a non-empty object of name: x (m)")
        return {k: _number(v, f"{where}.{k}") for k, v in value.items()}
    if kind.startswith("str"):
        if not isinstance(value, str):
            raise ScenarioError(f"{where} must be a string, got {value!r}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ScenarioError(f"{where} must be true or false, got {value!r}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where} must be an integer, got {value!r}")
        return value
    return _number(value, where)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _name_plate(plate: Plate, position: str, where: str) -> Plate:
    key = str(position).strip().upper()
    if key not in plate.positions:
        names = ", ".join(sorted(plate.positions))
        raise ScenarioError(f"{where}: unknown plate position {position!r} (use {names} or x in mm)")
    return replace(plate, position=key, x=plate.positions[key])


# the TOML layer (files in engineering units -> the SI dataclasses above), re-exported here
# lazily, so that either module can be imported first
_TOML_LAYER = ("builtin_scenarios", "load_scenario", "plate_override", "read_toml", "scenario_from_toml",
               "scenario_toml", "toml_value")


def __getattr__(name: str) -> Any:
    if name in _TOML_LAYER:
        from . import scenario_toml

        return getattr(scenario_toml, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
