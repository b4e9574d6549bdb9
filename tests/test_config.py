"""EnvConfig: the paper presets, overrides, YAML files and the validation errors."""
import math

import pytest
import yaml

import marl_vaa
from marl_vaa import EnvConfig, load_env_config, preset_names
from marl_vaa.config import FIELD_NAMES, MAX_UAVS, _max_packable_d_min



# ---------------------------------------------------------------------------- presets
@pytest.mark.parametrize("name, n", [("paper-8", 8), ("paper-16", 16)])
def test_paper_presets_match_section_v(name, n):
    """Sun et al. 2025, Section V: N UAVs, 50 x 50 m, altitude 30..50 m, d_min 0.5 m, 0.5 s x 200, 3 GHz."""
    assert name in preset_names()
    c = load_env_config(name)
    assert c.n_uavs == n
    assert c.x_range == (0.0, 50.0) and c.y_range == (0.0, 50.0)
    assert c.z_range == (30.0, 50.0)
    assert c.d_min == 0.5
    assert c.dt == 0.5
    assert c.max_cycles == 200
    assert c.max_cycles * c.dt == pytest.approx(100.0)  # T = 100 s
    assert c.wavelength == pytest.approx(0.1)
    assert 299_792_458.0 / c.wavelength == pytest.approx(3e9, rel=1e-3)  # 3 GHz carrier
    assert c.motion == "drift"  # the paper lets the wind carry the UAVs
    assert c.bs_position[2] == 0.0  # ground base station
    # every tuple field is a tuple again after YAML lists
    assert all(isinstance(getattr(c, f), tuple) for f in ("x_range", "y_range", "z_range", "bs_position"))


def test_unknown_preset_names_the_allowed_ones():
    with pytest.raises(ValueError, match=r"unknown preset 'paper-9'.*paper-16.*paper-8"):
        load_env_config("paper-9")


def test_defaults_are_valid_and_to_dict_is_plain():
    c = EnvConfig().validate()
    d = c.to_dict()
    assert set(d) == set(FIELD_NAMES)
    assert isinstance(d["z_range"], list)
    yaml.safe_dump(d)  # plain data


# ---------------------------------------------------------------------------- overrides and files
def test_keyword_overrides_through_parallel_env():
    env = marl_vaa.parallel_env(preset="paper-8", wind="dryden", wind_speed=8.0)
    c = env.config
    assert (c.wind, c.wind_speed, c.n_uavs) == ("dryden", 8.0, 8)
    assert isinstance(c.wind_speed, float)
    # everything not overridden still comes from the preset
    assert c.motion == "drift" and c.max_cycles == 200
    # the core was built from the overridden config
    assert env.core.config is c and len(env.possible_agents) == 8


def test_override_int_is_coerced_to_float():
    c = load_env_config("paper-16", wind_speed=8, dt=1)
    assert c.wind_speed == 8.0 and isinstance(c.wind_speed, float)
    assert c.dt == 1.0 and isinstance(c.dt, float)
    assert c.n_uavs == 16


def test_yaml_file_with_preset_key(tmp_path):
    p = tmp_path / "exp.yaml"
    p.write_text("preset: paper-16\nwind: shear\nwind_speed: 3\nz_range: [35, 45]\n")
    c = load_env_config(path=p)
    assert c.n_uavs == 16  # from the preset named in the file
    assert c.wind == "shear" and c.wind_speed == 3.0
    assert c.z_range == (35.0, 45.0)
    assert c.d_min == 0.5  # preset value kept
    # keyword overrides beat the file; the file beats the preset
    c2 = load_env_config(path=str(p), wind_speed=7.5, n_uavs=12)
    assert (c2.wind, c2.wind_speed, c2.n_uavs) == ("shear", 7.5, 12)
    # and the parallel env accepts the file
    env = marl_vaa.parallel_env(preset=None, config_path=p, info_oracle=False)
    assert env.config.n_uavs == 16 and env.config.wind == "shear"


def test_yaml_roundtrip_of_to_dict(tmp_path):
    c = load_env_config("paper-8", wind="gust", agent_id=True, mainlobe=0.01)
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(c.to_dict()))
    assert load_env_config(path=p) == c


def test_yaml_file_unknown_key_names_file_and_key(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("preset: paper-8\nwind_sped: 3\n")
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['wind_sped'\] in .*bad\.yaml.*allowed:.*wind_speed"):
        load_env_config(path=p)


def test_yaml_file_must_be_a_mapping(tmp_path):
    p = tmp_path / "list.yaml"
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="expected a mapping"):
        load_env_config(path=p)


def test_config_object_plus_overrides():
    base = load_env_config("paper-8")
    c = load_env_config(base, n_uavs=10)
    assert c.n_uavs == 10 and base.n_uavs == 8  # the original is not mutated
    env = marl_vaa.parallel_env(base, observation="paper", info_oracle=False)
    assert env.config.observation == "paper" and base.observation == "local"


# ---------------------------------------------------------------------------- validation errors
@pytest.mark.parametrize(
    "overrides, pattern",
    [
        ({"wind_sped": 3.0}, r"unknown config key\(s\) \['wind_sped'\].*allowed: .*wind_speed"),
        ({"n_uavs": 1}, r"n_uavs must be an integer >= 2, got 1"),
        ({"dt": True}, r"dt must be a finite number > 0, got True"),  # (YAML's yes / true is not a number)
        ({"n_uavs": 0}, r"n_uavs must be an integer >= 2"),
        ({"n_uavs": 2.5}, r"n_uavs must be an integer >= 2"),
        ({"n_uavs": True}, r"n_uavs must be an integer >= 2"),
        ({"wavelength": 0.0}, r"wavelength must be a finite number > 0"),
        ({"wavelength": -0.1}, r"wavelength must be a finite number > 0"),
        ({"wavelength": math.inf}, r"wavelength must be a finite number > 0"),
        ({"dt": 0.0}, r"dt must be a finite number > 0"),
        ({"dt": -0.5}, r"dt must be a finite number > 0"),
        ({"z_range": (50.0, 30.0)}, r"z_range: z_min \(50.0\) must be < z_max \(30.0\)"),
        ({"z_range": (40.0, 40.0)}, r"z_range: z_min \(40.0\) must be < z_max \(40.0\)"),
        ({"z_range": (-5.0, 40.0)}, r"z_range: z_min must be >= 0"),
        ({"x_range": (10.0, 0.0)}, r"x_range"),
        ({"d_min": -1.0}, r"d_min must be a finite number >= 0"),
        ({"n_uavs": 1000, "d_min": 10.0}, r"d_min 10.0 m is too large.*allowed: 0 <= d_min <= 4.7\d* m for n_uavs=1000"),
        ({"wind": "hurricane"}, r"unknown wind 'hurricane'; allowed: .*constant.*dryden.*gust.*paper_turbulence.*shear"),
        ({"motion": "teleport"}, r"unknown motion 'teleport'; allowed: drift, hold"),
        ({"sampler": "montecarlo"}, r"unknown sampler 'montecarlo'; allowed: fibonacci, grid"),
        ({"observation": "global"}, r"unknown observation 'global'; allowed: local, paper"),
        ({"reward": "linear"}, r"unknown reward 'linear'; allowed: ratio, db"),
        ({"action_mode": "binary"}, r"unknown action_mode 'binary'; allowed: continuous, discrete"),
        ({"directivity_domain": "cube"}, r"unknown directivity_domain 'cube'"),
        ({"dtype": "float16"}, r"unknown dtype 'float16'; allowed: float32, float64"),
        ({"max_cycles": 0}, r"max_cycles must be an integer >= 1"),
        ({"wind_speed": -1.0}, r"wind_speed must be a finite number >= 0"),
        ({"position_noise": math.nan}, r"position_noise must be a finite number >= 0"),
        ({"sidelobe_weight": -0.5}, r"sidelobe_weight must be a finite number >= 0, got -0.5"),
        ({"n_levels": 1}, r"n_levels must be an integer >= 2"),
        ({"mainlobe": 4.0}, r"mainlobe must be null .* \[0, pi\)"),
        ({"bs_position": (1.0, 2.0)}, r"bs_position must be three finite coordinates"),
        ({"wind_params": [1, 2]}, r"wind_params must be a mapping"),
        ({"n_uavs": MAX_UAVS + 1}, rf"n_uavs must be <= {MAX_UAVS}, got {MAX_UAVS + 1}: .*N x N"),
        ({"n_uavs": 10_000}, r"n_uavs must be <= .*time and memory per step"),
        ({"agent_id": "yes"}, r"agent_id must be true or false, got 'yes'"),
        ({"agent_id": 1}, r"agent_id must be true or false, got 1"),
        ({"info_oracle": "false"}, r"info_oracle must be true or false, got 'false'"),
        ({"wind_speed": "fast"}, r"wind_speed must be a finite number >= 0, got 'fast'"),
        ({"wind_direction": "north"}, r"wind_direction must be a finite angle"),
        ({"max_cycles": True}, r"max_cycles must be an integer >= 1"),
        ({"wind": "dryden", "wind_params": {"intensity": "huge"}},
         r"wind_params for wind 'dryden': intensity must be one of .*light.*got 'huge'"),
        ({"wind": "gust", "wind_params": {"gust_amplitude": -3.0}}, r"wind_params for wind 'gust': gust_amplitude"),
        ({"wind": "constant", "wind_params": {"intensity": "light"}},
         r"wind_params for wind 'constant': wind model 'constant' has no parameter\(s\) 'intensity'"),
        ({"wind": "random", "wind_params": {"types": ["tornado"]}}, r"wind_params for wind 'random': .*'tornado'"),
        ({"wind_speed": 500.0, "wind": "random", "wind_params": {"speed_range": [0, 500]}},
         r"wind_params for wind 'random': speed_range"),
        ({"motion_params": {"gain": 1}}, r"motion_params for motion 'drift'"),
        ({"sampler_params": {"n_pts": 5}}, r"sampler_params for sampler 'fibonacci'"),
    ],
)
def test_invalid_values_raise_naming_field_and_range(overrides, pattern):
    with pytest.raises(ValueError, match=pattern):
        load_env_config("paper-8", **overrides)


def test_names_come_from_the_registries():
    """Each choice field accepts exactly the names of the registry beside what it names."""
    from marl_vaa.motion import MOTION_MODELS
    from marl_vaa.physics.sidelobes import FIXED_SAMPLER_NAMES, SAMPLERS
    from marl_vaa.wind import WIND_MODELS

    for name in WIND_MODELS:
        params = {"segments": [[0.0, "constant"]]} if name == "schedule" else {}
        assert load_env_config("paper-8", wind=name, wind_params=params).wind == name
    for name in MOTION_MODELS:
        assert load_env_config("paper-8", motion=name).motion == name
    assert set(FIXED_SAMPLER_NAMES) == {"fibonacci", "grid"} and set(FIXED_SAMPLER_NAMES) < set(SAMPLERS)
    with pytest.raises(ValueError, match="unknown sampler 'refined'"):  # refined has no fixed direction set
        load_env_config("paper-8", sampler="refined", sampler_params={})


def test_wind_parameters_are_checked_when_the_config_loads_not_when_the_core_is_built():
    """A bad wind value fails in load_env_config, before anything is built or written."""
    with pytest.raises(ValueError, match="wind_params for wind 'dryden'"):
        load_env_config("paper-8", wind="dryden", wind_params={"intensity": 3})
    ok = load_env_config("paper-8", wind="dryden", wind_params={"intensity": "severe"})
    assert ok.wind_params == {"intensity": "severe"}


def test_replace_is_a_validated_copy():
    base = load_env_config("paper-8")
    c = base.replace(n_uavs=10, wind="gust", x_range=[0, 60])
    assert (c.n_uavs, c.wind, c.x_range) == (10, "gust", (0.0, 60.0)) and base.n_uavs == 8
    assert base.replace() == base and base.replace() is not base
    assert c == load_env_config(base, n_uavs=10, wind="gust", x_range=(0, 60))  # the older spelling agrees
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['nuavs'\] in the changed fields"):
        base.replace(nuavs=3)
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['nuavs'\] in --set"):  # named as typed
        base.replace("--set", nuavs=3)
    with pytest.raises(ValueError, match="n_uavs must be an integer >= 2"):
        base.replace(n_uavs=1)
    assert EnvConfig.from_dict(c.to_dict()) == c
    ev = load_env_config("paper-8", action_mode="discrete", sidelobe_weight=0.0).for_evaluation(info_oracle=False)
    assert ev.action_mode == "continuous" and ev.info_oracle is False and ev.sidelobe_weight == 1.0


def test_invalid_values_rejected_by_every_face():
    import gymnasium

    with pytest.raises(ValueError, match="n_uavs"):
        marl_vaa.parallel_env(n_uavs=1)
    with pytest.raises(ValueError, match="unknown wind"):
        marl_vaa.env(wind="nope")
    with pytest.raises(ValueError, match="unknown reward"):
        gymnasium.make("marl_vaa/VAACentralised-v0", reward="nope")
    with pytest.raises(ValueError, match="unknown config key"):
        marl_vaa.SwarmVectorEnv(num_envs=2, bogus=1)


def test_packing_bound_is_tight_at_the_reported_limit():
    """The d_min limit in the error message is where the volume bound flips."""
    d = _max_packable_d_min(1000, (0.0, 50.0), (0.0, 50.0), (30.0, 50.0))
    load_env_config("paper-8", n_uavs=1000, d_min=0.999 * d)  # accepted
    with pytest.raises(ValueError, match="d_min"):
        load_env_config("paper-8", n_uavs=1000, d_min=1.001 * d)


def test_a_wind_model_change_names_where_the_other_models_parameters_came_from():
    with pytest.raises(ValueError, match=r"has no parameter\(s\) 'intensity'.*\(wind_params \{'intensity': 'moderate'\} "
                                         r"came with the scenario or config: .*wind_params=\{\} for its defaults"):
        load_env_config("realistic-8", wind="constant")  # the preset's Dryden intensity stays behind
    with pytest.raises(ValueError) as e:
        load_env_config("paper-8", wind="gust", wind_params={"gust_amplitude": -3.0})  # not a model change: no hint
    assert "came with the scenario" not in str(e.value)


def test_a_misspelled_scenario_key_gets_the_closest_field():
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['wind_sped'\] in keyword overrides "
                                         r"\(did you mean 'wind_speed' for 'wind_sped'\?\); allowed: n_uavs"):
        load_env_config("paper-8", wind_sped=8.0)
