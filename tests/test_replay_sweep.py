import pytest

from replay.studies.sweep import SweepError, load_sweep


def _spec(tmp_path, text):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return p


def test_spec_combinations_and_scenarios(tmp_path):
    spec = load_sweep(_spec(tmp_path, '''
scenario = "quick"
[parameters]
seed = [1, 2]
"plate.position" = ["A", "B"]
"plate.speed_mm_s" = [10.0]
strength_reduction = [1.0, 1.2]
'''))
    combos = spec.combinations()
    assert len(combos) == 8
    s = spec.scenario({"seed": 2, "plate.position": "B", "plate.speed_mm_s": 10.0, "strength_reduction": 1.2})
    assert (s.seed, s.plate.position, s.plate.speed, s.strength_reduction) == (2, "B", pytest.approx(0.01), 1.2)
    s = spec.scenario({"plate.x_mm": -25.0})
    assert s.plate.x == pytest.approx(-0.025) and s.plate.position is None


@pytest.mark.parametrize("text, message", [
    ('scenario = "quick"\n', r"\[parameters\] must list at least one parameter"),
    ('[parameters]\nseed = 3\n', r"parameters.seed must be a non-empty list"),
    ('colour = 1\n[parameters]\nseed = [1]\n', r"unknown key\(s\) colour"),
    ('scenario = "quick"\n[parameters]\n"pile.height_mm" = [-5]\n', r"pile.height must be > 0"),
    ('scenario = "quick"\n[parameters]\n"plate.position" = ["Q"]\n', r"unknown plate position 'Q'"),
    ('[parameters\n', r"invalid TOML"),
])
def test_bad_specs_give_one_line_errors(tmp_path, text, message):
    with pytest.raises(SweepError, match=message) as info:
        load_sweep(_spec(tmp_path, text))
    assert "\n" not in str(info.value) and "spec.toml" in str(info.value)
