import math

import pytest

from sim.scenario import Scenario, ScenarioError, load_scenario, plate_override, scenario_from_toml


@pytest.mark.parametrize("name", ["paper", "quick"])
def test_builtin_scenarios_load_and_round_trip(name):
    s = load_scenario(name)
    assert s.name == name
    assert Scenario.from_dict(s.to_dict()) == s


def test_units_are_converted_to_si():
    s = load_scenario("paper")
    assert s.box.width == pytest.approx(0.2)
    assert s.material.shear_modulus == pytest.approx(469e6)
    assert s.bond.normal_stiffness == pytest.approx(1670e9)
    assert s.bond.area == pytest.approx(math.pi * 0.0008**2)
    assert s.bond.polar_moment == pytest.approx(math.pi * 0.0008**4 / 2)
    framed = scenario_from_toml({"plate": {"frame_stiffness_n_mm": 5, "mass_g": 2.4}}, "framed.toml")
    assert (framed.plate.frame_stiffness, framed.plate.mass) == (pytest.approx(5000.0), pytest.approx(0.0024))
    assert s.plate.frame_stiffness == 0.0  # the paper's plate: rigid, displacement-controlled


def test_plate_positions_and_overrides():
    s = load_scenario("paper")
    assert s.with_overrides(plate_position="a").plate.x == pytest.approx(-0.0525)
    assert s.with_overrides(plate_x=-0.070).plate.x == pytest.approx(-0.070)
    assert s.with_overrides(plate_x=-0.070).plate.position is None
    assert s.with_overrides(**plate_override("-70")) == s.with_overrides(plate_x=-0.070)
    with pytest.raises(ScenarioError, match="not both"):
        s.with_overrides(plate_position="A", plate_x=-0.05)
    with pytest.raises(ScenarioError, match="unknown plate position 'Z'"):
        s.with_overrides(plate_position="Z")


def test_strength_reduction_divides_shear_strength_and_tan_phi_only():
    s = load_scenario("paper").with_overrides(strength_reduction=1.12)
    base = load_scenario("paper")
    assert s.effective_shear_strength == pytest.approx(base.effective_shear_strength / 1.12)
    assert s.effective_friction == pytest.approx(base.material.friction / 1.12)
    assert s.effective_normal_strength == pytest.approx(base.effective_normal_strength)
    assert s.effective_rolling_friction == base.material.rolling_friction


def test_strength_reduction_divides_rolling_friction_when_the_scenario_says_so():
    from dataclasses import replace

    base = load_scenario("paper-soil")
    s = replace(base, strength_reduction_rolling=True).with_overrides(strength_reduction=1.25)
    assert s.effective_rolling_friction == pytest.approx(base.material.rolling_friction / 1.25)
    assert s.effective_friction == pytest.approx(base.material.friction / 1.25)
    assert replace(s, strength_reduction=1.0).effective_rolling_friction == base.material.rolling_friction
    # TOML and the log's dict carry the flag; anything but a boolean is refused in one line
    toml = scenario_from_toml({"strength_reduction_rolling": True, "strength_reduction": 1.25}, "s.toml")
    assert toml.strength_reduction_rolling and toml.effective_rolling_friction == pytest.approx(
        load_scenario("paper").material.rolling_friction / 1.25)
    assert Scenario.from_dict(s.to_dict(), "log").effective_rolling_friction == s.effective_rolling_friction
    with pytest.raises(ScenarioError, match="s.toml: strength_reduction_rolling must be true or false"):
        scenario_from_toml({"strength_reduction_rolling": 1}, "s.toml")
    with pytest.raises(ScenarioError, match="log: strength_reduction_rolling must be true or false"):
        Scenario.from_dict({**s.to_dict(), "strength_reduction_rolling": "yes"}, "log")


def test_strength_reduction_divides_the_bonds_normal_strength_when_the_scenario_says_so():
    from dataclasses import replace

    base = load_scenario("paper-soil")
    s = replace(base, strength_reduction_normal=True).with_overrides(strength_reduction=1.25)
    assert s.effective_normal_strength == pytest.approx(base.effective_normal_strength / 1.25)
    assert s.effective_shear_strength == pytest.approx(base.effective_shear_strength / 1.25)
    assert replace(s, strength_reduction_normal=False).effective_normal_strength == base.effective_normal_strength
    toml = scenario_from_toml({"strength_reduction_normal": True, "strength_reduction": 2.0}, "s.toml")
    assert toml.effective_normal_strength == pytest.approx(Scenario().effective_normal_strength / 2)
    assert Scenario.from_dict(s.to_dict(), "log").effective_normal_strength == s.effective_normal_strength
    with pytest.raises(ScenarioError, match="s.toml: strength_reduction_normal must be true or false"):
        scenario_from_toml({"strength_reduction_normal": "no"}, "s.toml")


def test_the_packing_never_sees_the_reduction_of_rolling_friction_or_normal_strength():
    from dataclasses import replace

    from sim.packing import packing_scenario, pile_key

    s = load_scenario("paper-soil")
    on = replace(s, strength_reduction_rolling=True, strength_reduction_normal=True, strength_reduction=1.3)
    assert packing_scenario(on).effective_rolling_friction == s.material.rolling_friction
    assert packing_scenario(on).effective_normal_strength == s.effective_normal_strength
    assert pile_key(on) == pile_key(s)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"pile": {"height_mm": -1}}, r"pile.height must be > 0"),
        ({"material": {"restitution": 0}}, r"material.restitution must be in \(0, 1\]"),
        ({"material": {"friction": "a lot"}}, r"material.friction must be a finite number"),
        ({"bond": {"radius_mm": 5}}, r"bond.radius must be > 0 and at most the grain radius"),
        ({"pile": {"colour": 3}}, r"unknown key\(s\) in \[pile\]: colour"),
        ({"wind": {}}, r"unknown key\(s\) wind"),
        ({"seed": 1.5}, r"seed must be an integer"),
        ({"plate": {"position": "B", "x_mm": -60}}, r"plate.position or plate.x_mm, not both"),
        ({"plate": {"frame_stiffness_n_mm": -1}}, r"plate.frame_stiffness must be >= 0 \(0 = a rigid frame\)"),
        ({"plate": {"mass_g": 0}}, r"plate.mass must be > 0"),
    ],
)
def test_bad_values_give_one_line_errors(data, message):
    with pytest.raises(ScenarioError, match=message) as info:
        scenario_from_toml(data, "my.toml")
    assert str(info.value).startswith("my.toml: ")
    assert "\n" not in str(info.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[pile\n")
    with pytest.raises(ScenarioError, match="bad.toml: invalid TOML"):
        load_scenario(bad)


def test_derived_geometry():
    s = load_scenario("paper")
    assert s.pile_top_y == pytest.approx(s.box.y_floor + s.pile.height)
    assert s.surface_y(s.pile.crest_x - 0.01) == pytest.approx(s.pile_top_y)
    assert s.surface_y(s.toe_x + 0.001) == pytest.approx(s.box.y_floor)
    assert s.probe_e_xy[0] == pytest.approx(s.pile.crest_x)


def test_builtin_scenarios_are_the_files_in_sim_scenarios():
    from importlib import resources

    from sim.scenario import builtin_scenarios

    files = sorted(p.name[:-5] for p in resources.files("sim").joinpath("scenarios").iterdir()
                   if p.name.endswith(".toml"))
    assert builtin_scenarios() == tuple(files) and {"paper", "quick"} <= set(files)
    for name in files:
        assert load_scenario(name).name == name
    with pytest.raises(ScenarioError, match="built-ins: " + ", ".join(files)):
        load_scenario("no-such-scenario")


def test_a_log_scenario_from_before_probe_mode_and_bond_softening_reads_as_the_model_it_ran():
    from sim.scenario import Scenario, ScenarioError

    d = load_scenario("paper").to_dict()
    del d["probe_e"]["mode"], d["bond"]["softening"], d["strength_reduction_rolling"], d["strength_reduction_normal"]
    for key in ("frame_stiffness", "mass", "frame_damping"):
        del d["plate"][key]
    s = Scenario.from_dict(d, "old.mcap")
    assert s.probe_e.mode == "followed" and s.bond.softening == 0.0 and s.strength_reduction_rolling is False
    assert s.strength_reduction_normal is False
    assert s.plate.frame_stiffness == 0.0  # a rigid plate, as every run before compliant frames
    del d["bond"]["damping"]  # a field every log has written is still required
    with pytest.raises(ScenarioError, match="'bond' lacks damping"):
        Scenario.from_dict(d, "old.mcap")


def test_toml_value_reads_back_every_toml_key_of_a_scenario():
    from sim.scenario import scenario_toml, toml_value

    data, _ = scenario_toml("paper-soil")
    s = load_scenario("paper-soil")
    for section, table in data.items():
        if not isinstance(table, dict):
            assert toml_value(s, section) == table
            continue
        for key, value in table.items():
            if key == "positions_mm":
                continue
            got = toml_value(s, f"{section}.{key}")
            assert got == (pytest.approx(value) if isinstance(value, float) else value), (section, key)
    with pytest.raises(ScenarioError, match="unknown scenario key 'plate.colour'"):
        toml_value(s, "plate.colour")
