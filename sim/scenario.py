"""Scenarios: every parameter of a slope-loading run, read from TOML.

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
>>> s = load_scenario("quick")
>>> s.name
'quick'
>>> s.with_overrides(seed=7, plate_position="A").seed
7
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any



def builtin_scenarios() -> tuple[str, ...]:
    """Names of the built-in scenarios: every ``sim/scenarios/<name>.toml`` (a new scenario is
    one file there)."""
    folder = resources.files("sim").joinpath("scenarios")
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))

#: The paper's four plate positions (section 3.1), x of the plate centre in mm.
PAPER_PLATE_POSITIONS_MM = {"A": -52.5, "B": -62.5, "C": -72.5, "D": -82.5}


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
    positions: dict[str, float] = field(
        default_factory=lambda: {k: v * 1e-3 for k, v in PAPER_PLATE_POSITIONS_MM.items()}
    )


@dataclass(frozen=True)
class ProbeE:
    """Monitoring point E at the crest: the mean velocity of grains within ``radius`` of it."""

    #: position of E, m; None = at the crest on the pile surface
    x: float | None = None
    y: float | None = None
    radius: float = 0.006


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
    #: tan(friction angle); the normal bond strength is unchanged
    strength_reduction: float = 1.0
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
    def effective_shear_strength(self) -> float:
        """c_k = c / k for the tangential bond strength, Pa (scaled)."""
        return self.bond.shear_strength * self.bond.strength_scale / self.strength_reduction

    @property
    def effective_normal_strength(self) -> float:
        """Normal bond strength, Pa (scaled; not reduced)."""
        return self.bond.normal_strength * self.bond.strength_scale

    # --- (de)serialisation ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """SI dict of every parameter (JSON-able), as written into the log."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scenario":
        """Inverse of :meth:`to_dict`; unknown keys are ignored (newer logs)."""
        kwargs: dict[str, Any] = {}
        for f in fields(cls):
            if f.name not in data:
                continue
            value = data[f.name]
            sub = _SECTIONS.get(f.name)
            if sub is not None:
                known = {g.name for g in fields(sub)}
                value = sub(**{k: v for k, v in value.items() if k in known})
            kwargs[f.name] = value
        return cls(**kwargs)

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
            ("plate.x", self.box.x_min < self.plate.x < self.box.x_max, "must lie inside the box"),
            ("plate.width", 0 < self.plate.width < self.box.width, "must be > 0 and less than the box width"),
            ("plate.speed", self.plate.speed >= 0, "must be >= 0"),
            ("plate.load_duration", self.plate.load_duration >= 0, "must be >= 0"),
            ("plate.start_gap", self.plate.start_gap >= 0, "must be >= 0"),
            ("probe_e.radius", self.probe_e.radius > 0, "must be > 0"),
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
        for name, ok, why in checks:
            if not ok or (isinstance(ok, float) and math.isnan(ok)):
                raise ScenarioError(f"{source}: {name} {why}")


_SECTIONS = {"box": Box, "pile": Pile, "material": Material, "bond": Bond, "plate": Plate,
             "probe_e": ProbeE, "packing": Packing, "run": Run}


# --- TOML -> SI ---------------------------------------------------------------------------
# Each TOML key maps to (section field, factor to SI). Keys carry their unit in their name.
_MM = 1e-3
_TOML_KEYS: dict[str, dict[str, tuple[str, float]]] = {
    "box": {"width_mm": ("width", _MM), "height_mm": ("height", _MM)},
    "pile": {
        "particle_diameter_mm": ("particle_diameter", _MM),
        "diameter_spread": ("diameter_spread", 1.0),
        "height_mm": ("height", _MM),
        "crest_x_mm": ("crest_x", _MM),
        "slope_angle_deg": ("slope_angle_deg", 1.0),
        "fixed_boundary_mm": ("fixed_boundary", _MM),
        "bond_gap_mm": ("bond_gap", _MM),
    },
    "material": {
        "density_kg_m3": ("density", 1.0),
        "shear_modulus_mpa": ("shear_modulus", 1e6),
        "poisson_ratio": ("poisson_ratio", 1.0),
        "friction": ("friction", 1.0),
        "rolling_friction": ("rolling_friction", 1.0),
        "restitution": ("restitution", 1.0),
        "wall_friction": ("wall_friction", 1.0),
    },
    "bond": {
        "normal_stiffness_gn_m3": ("normal_stiffness", 1e9),
        "tangential_stiffness_gn_m3": ("tangential_stiffness", 1e9),
        "normal_strength_mpa": ("normal_strength", 1e6),
        "shear_strength_mpa": ("shear_strength", 1e6),
        "radius_mm": ("radius", _MM),
        "stiffness_scale": ("stiffness_scale", 1.0),
        "strength_scale": ("strength_scale", 1.0),
        "damping": ("damping", 1.0),
    },
    "plate": {
        "width_mm": ("width", _MM),
        "speed_mm_s": ("speed", _MM),
        "load_duration_s": ("load_duration", 1.0),
        "start_gap_mm": ("start_gap", _MM),
    },
    "probe_e": {"x_mm": ("x", _MM), "y_mm": ("y", _MM), "radius_mm": ("radius", _MM)},
    "packing": {
        "settle_time_s": ("settle_time", 1.0),
        "rest_time_s": ("rest_time", 1.0),
        "rest_speed_mm_s": ("rest_speed", _MM),
    },
    "run": {
        "duration_s": ("duration", 1.0),
        "frame_interval_s": ("frame_interval", 1.0),
        "dt_s": ("dt", 1.0),
        "dt_safety": ("dt_safety", 1.0),
        "gravity_m_s2": ("gravity", 1.0),
    },
}
_TOP_KEYS = {"name", "seed", "strength_reduction", "description"}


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


def plate_override(text: str | None) -> dict[str, Any]:
    """The ``with_overrides`` keywords of a user's plate text: a name (``"B"``) or x in mm.

    Examples
    --------
    >>> plate_override("b"), plate_override("-70")
    ({'plate_position': 'B'}, {'plate_x': -0.07})
    >>> plate_override(None)
    {}
    """
    if text is None:
        return {}
    try:
        return {"plate_x": float(text) * _MM}
    except ValueError:
        return {"plate_position": str(text).strip().upper()}


def scenario_from_toml(data: dict[str, Any], source: str = "scenario") -> Scenario:
    """Build a :class:`Scenario` from parsed TOML (mm/engineering units in key names)."""
    unknown = set(data) - _TOP_KEYS - set(_TOML_KEYS)
    if unknown:
        raise ScenarioError(f"{source}: unknown key(s) {', '.join(sorted(unknown))}")
    defaults = Scenario()
    sections: dict[str, Any] = {}
    for sec, keymap in _TOML_KEYS.items():
        table = data.get(sec, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{source}: [{sec}] must be a table")
        allowed = set(keymap) | ({"position", "x_mm", "positions_mm"} if sec == "plate" else set())
        bad = set(table) - allowed
        if bad:
            raise ScenarioError(f"{source}: unknown key(s) in [{sec}]: {', '.join(sorted(bad))}")
        kwargs = {}
        for key, (name, factor) in keymap.items():
            if key in table:
                kwargs[name] = _number(table[key], f"{source}: {sec}.{key}") * factor
        section = replace(getattr(defaults, sec), **kwargs)
        if sec == "plate":
            if "positions_mm" in table:
                pos = table["positions_mm"]
                if not isinstance(pos, dict) or not pos:
                    raise ScenarioError(f"{source}: plate.positions_mm must be a table of name = x_mm")
                section = replace(section, positions={
                    str(k).upper(): _number(v, f"{source}: plate.positions_mm.{k}") * _MM for k, v in pos.items()})
            if "x_mm" in table and "position" in table:
                raise ScenarioError(f"{source}: give plate.position or plate.x_mm, not both")
            if "x_mm" in table:
                section = replace(section, position=None, x=_number(table["x_mm"], f"{source}: plate.x_mm") * _MM)
            else:
                text = str(table.get("position", section.position or "B"))
                at = plate_override(text)
                section = (replace(section, position=None, x=at["plate_x"]) if "plate_x" in at
                           else _name_plate(section, text, f"{source}: plate.position"))
        sections[sec] = section
    top = {}
    if "name" in data:
        top["name"] = str(data["name"])
    if "seed" in data:
        seed = data["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ScenarioError(f"{source}: seed must be an integer, got {seed!r}")
        top["seed"] = seed
    if "strength_reduction" in data:
        top["strength_reduction"] = _number(data["strength_reduction"], f"{source}: strength_reduction")
    scenario = Scenario(**top, **sections)
    scenario.validate(source)
    return scenario


def read_toml(path: str | Path, error: type[Exception] = ScenarioError, what: str = "file",
              allowed: set[str] | None = None) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed file, or (with ``allowed``) a
    top-level key not in ``allowed``, raises ``error`` with one line naming the file
    (``what`` says what kind of file it should have been)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: invalid TOML ({exc})") from None
    unknown = set(data) - allowed if allowed is not None else set()
    if unknown:
        raise error(f"{path}: unknown key(s) {', '.join(sorted(unknown))} "
                    f"(a {what} has {', '.join(sorted(allowed))})")
    return data


def scenario_toml(name_or_path: str | Path) -> tuple[dict[str, Any], str]:
    """The parsed TOML of a built-in scenario or a file, and a name for it in messages.

    For tools that change TOML keys before building the scenario (sweeps).
    """
    builtins = builtin_scenarios()
    if str(name_or_path) in builtins:
        text = resources.files("sim").joinpath("scenarios", f"{name_or_path}.toml").read_text()
        source = f"built-in scenario {name_or_path!r}"
        try:
            return tomllib.loads(text), source
        except tomllib.TOMLDecodeError as exc:  # pragma: no cover - the built-ins are tested
            raise ScenarioError(f"{source}: invalid TOML ({exc})") from None
    what = f"scenario file (built-ins: {', '.join(builtins)})"
    return read_toml(name_or_path, ScenarioError, what), str(Path(name_or_path))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario (:func:`builtin_scenarios`: ``"paper"``, ``"quick"``) or a TOML file.

    Raises
    ------
    ScenarioError
        One line naming the file and the bad key or value.
    """
    return scenario_from_toml(*scenario_toml(name_or_path))
