"""yaml_input: YAML mapping files and --set overrides give one clear line for every mistake."""

import pytest

from marl_vaa.yaml_input import apply_sets, parse_sets, read_yaml_mapping


@pytest.mark.parametrize("text, match", [
    ("algo: mappo\nenv: {preset: paper-8\n", r"not valid YAML \(.* at line \d+, column \d+\)"),
    ("- algo\n- mappo\n", r"expected a mapping of config fields \('key: value' lines\), got a YAML list"),
    ("just a string\n", r"got a YAML str"),
    ("1: x\n", r"config keys must be names, got 1"),
])
def test_bad_files_give_one_line_naming_the_file(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ValueError, match=match) as e:
        read_yaml_mapping(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_empty_file_is_an_empty_mapping_and_a_missing_file_is_named(tmp_path):
    (tmp_path / "e.yaml").write_text("# nothing\n")
    assert read_yaml_mapping(tmp_path / "e.yaml") == {}
    with pytest.raises(FileNotFoundError, match="no training config file at"):
        read_yaml_mapping(tmp_path / "missing.yaml", what="training config")


def test_sets_use_dotted_keys_and_yaml_values_without_touching_the_input():
    base = {"train": {"lr": 0.1}, "env": {"wind": "constant"}}
    out = apply_sets(base, ["train.lr=0.001", "env.wind_params.intensity=moderate", "seed=3", "env.agent_id=true"])
    assert out == {"train": {"lr": 0.001}, "env": {"wind": "constant", "wind_params": {"intensity": "moderate"},
                                                    "agent_id": True}, "seed": 3}
    assert base == {"train": {"lr": 0.1}, "env": {"wind": "constant"}}
    assert parse_sets(["wind=dryden"]) == {"wind": "dryden"}


@pytest.mark.parametrize("item, match", [
    ("lr", r"--set expects KEY=VALUE, got 'lr'"),
    ("a..b=1", r"empty key"),
    ("x=[1, 2", r"--set x=\[1, 2: the value is not valid YAML"),
    ("seed.x=1", r"'seed' is not a mapping"),
])
def test_bad_sets_are_named(item, match):
    with pytest.raises(ValueError, match=match):
        apply_sets({"seed": 0}, [item])


def test_exponent_floats_are_numbers():
    """YAML 1.2 floats: ``lr: 1e-3`` is a number in files and in --set (PyYAML alone reads a string)."""
    from marl_vaa.yaml_input import parse_sets, parse_yaml_mapping

    assert parse_yaml_mapping("lr: 1e-3\nsteps: 5E+4\nname: 1e3x\n", source="t") == {
        "lr": 0.001, "steps": 50000.0, "name": "1e3x"}
    assert parse_sets(["train.lr=2e-4"]) == {"train": {"lr": 2e-4}}
