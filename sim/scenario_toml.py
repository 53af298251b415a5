"""Scenario files: TOML in engineering units (the unit in every key name) -> :class:`Scenario`.

The built-in scenarios are the files in ``sim/scenarios/``; :func:`load_scenario` takes one of
their names or a path. Everything here converts and checks, then hands over to the SI
dataclasses of :mod:`sim.scenario` (which re-exports these functions).

Examples
--------
>>> load_scenario("quick").box.width
0.1
"""

from __future__ import annotations

import dataclasses

import tomllib
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

from .scenario import _SECTIONS, REQUIRED_SECTIONS, Scenario, ScenarioError, _from_json, _name_plate, _number


def builtin_scenarios() -> tuple[str, ...]:
    """Names of the built-in scenarios: every ``sim/scenarios/<name>.toml`` (a new scenario is
    one file there)."""
    folder = resources.files("sim").joinpath("scenarios")
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))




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
        "softening": ("softening", 1.0),
    },
    "plate": {
        "width_mm": ("width", _MM),
        "speed_mm_s": ("speed", _MM),
        "load_duration_s": ("load_duration", 1.0),
        "start_gap_mm": ("start_gap", _MM),
        "frame_stiffness_n_mm": ("frame_stiffness", 1e3),
        "mass_g": ("mass", 1e-3),
        "frame_damping": ("frame_damping", 1.0),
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
_TOP_KEYS = {"name", "seed", "strength_reduction", "strength_reduction_rolling", "strength_reduction_normal",
             "description"}


def toml_value(scenario: Scenario, key: str) -> Any:
    """The value of a TOML key (``"plate.speed_mm_s"``, ``"seed"``) of ``scenario``, in the
    key's unit: the inverse of the TOML -> SI reading, e.g. to label a run by a sweep's lever.

    Examples
    --------
    >>> s = load_scenario("paper")
    >>> toml_value(s, "plate.speed_mm_s"), toml_value(s, "material.friction"), toml_value(s, "seed")
    (5.0, 0.5, 1)
    """
    if "." not in key:
        if key not in _TOP_KEYS - {"description"}:
            raise ScenarioError(f"unknown scenario key {key!r}")
        return getattr(scenario, key)
    section, name = key.split(".", 1)
    if section == "plate" and name in ("position", "x_mm"):
        return scenario.plate.position if name == "position" else scenario.plate.x / _MM
    table = getattr(scenario, section) if section in _SECTIONS else None
    field_scale = _TOML_KEYS.get(section, {}).get(name)
    if field_scale is None:  # a key without a unit (probe_e.mode) is the field itself
        if table is None or name not in {f.name for f in dataclasses.fields(table)}:
            raise ScenarioError(f"unknown scenario key {key!r}")
        return getattr(table, name)
    return getattr(table, field_scale[0]) / field_scale[1]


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
        allowed = set(keymap) | ({"position", "x_mm", "positions_mm"} if sec == "plate" else set()) \
            | ({"mode"} if sec == "probe_e" else set())
        bad = set(table) - allowed
        if bad:
            raise ScenarioError(f"{source}: unknown key(s) in [{sec}]: {', '.join(sorted(bad))}")
        kwargs = {}
        for key, (name, factor) in keymap.items():
            if key in table:
                kwargs[name] = _number(table[key], f"{source}: {sec}.{key}") * factor
        section = replace(getattr(defaults, sec), **kwargs)
        if sec == "probe_e" and "mode" in table:
            section = replace(section, mode=str(table["mode"]))
        if sec == "plate":
            if "positions_mm" in table:
                pos = table["positions_mm"]
                if not isinstance(pos, dict) or not pos:
                    raise ScenarioError(f"{source}: plate.positions_mm must be a table of name = x_mm")
                upper = [str(k).upper() for k in pos]
                clash = sorted({k for k in pos if upper.count(str(k).upper()) > 1})
                if clash:
                    raise ScenarioError(f"{source}: plate.positions_mm names {', '.join(clash)} are the same "
                                        "position (names are not case-sensitive)")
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
    # the other top-level keys are checked as a log's scenario is (by their field's type)
    for f in dataclasses.fields(Scenario):
        if f.name in data and f.name in _TOP_KEYS - {"name"}:
            top[f.name] = _from_json(data[f.name], f, f"{source}: {f.name}")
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
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: invalid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}); TOML files must be UTF-8") from None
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
    data = read_toml(name_or_path, ScenarioError, what)
    missing = [sec for sec in REQUIRED_SECTIONS if sec not in data]
    if missing:
        raise ScenarioError(f"{name_or_path}: a scenario file needs the section(s) "
                            f"{', '.join(f'[{m}]' for m in missing)} (see sim/scenarios/quick.toml)")
    return data, str(Path(name_or_path))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario (:func:`builtin_scenarios`: ``"paper"``, ``"quick"``) or a TOML file.

    Raises
    ------
    ScenarioError
        One line naming the file and the bad key or value.
    """
    return scenario_from_toml(*scenario_toml(name_or_path))
