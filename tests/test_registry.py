"""The name registries: one per kind of name, each read by configs, validation and the policy-file loader."""

import io

import pytest
import torch

from marl_vaa.algos import policies
from marl_vaa.algos.ppo import WIRINGS
from marl_vaa.algos.registry import ALGOS, MODEL_BASED_ALGOS, RECURRENT_ALGOS, SB3_ACTION_MODES, SB3_ALGOS, algo_family
from marl_vaa.wind import BASIC_WIND_MODELS, COMPOSITE_WIND_MODELS, DEFAULT_RANDOM_TYPES, WIND_MODELS


def test_algorithm_names_have_one_home():
    import marl_vaa.train as train

    assert RECURRENT_ALGOS == WIRINGS + MODEL_BASED_ALGOS == ("mappo", "ppo_la", "beamgrad")
    assert ALGOS == RECURRENT_ALGOS + SB3_ALGOS and len(set(ALGOS)) == len(ALGOS)
    assert (train.ALGOS, train.RECURRENT_ALGOS, train.SB3_ALGOS) == (ALGOS, RECURRENT_ALGOS, SB3_ALGOS)
    assert set(SB3_ACTION_MODES) == set(SB3_ALGOS)
    assert [algo_family(a) for a in ALGOS] == ["recurrent"] * 3 + ["sb3"] * 4
    with pytest.raises(ValueError, match="unknown algorithm 'a2c'; allowed: mappo, ppo_la, beamgrad, ppo, ddpg, sac, dqn"):
        algo_family("a2c")


def test_sb3_module_reads_the_same_names():
    sb3 = pytest.importorskip("marl_vaa.algos.sb3_baselines")
    assert sb3.SB3_ALGOS is SB3_ALGOS and set(sb3.CENTRALISED_ALGOS) == set(SB3_ALGOS) - {"dqn"}


def test_wind_names_have_one_home():
    assert WIND_MODELS == {**BASIC_WIND_MODELS, **COMPOSITE_WIND_MODELS}
    assert DEFAULT_RANDOM_TYPES == tuple(BASIC_WIND_MODELS)
    from marl_vaa.wind.composite import RandomWind

    assert RandomWind.DEFAULT_TYPES == DEFAULT_RANDOM_TYPES
    with pytest.raises(ValueError, match=r"random wind types must be basic wind models, got 'random_schedule'"):
        RandomWind(1, 2, types=("constant", "random_schedule"))


def test_reference_policy_names_build_their_policies():
    for name, cls in policies.POLICY_NAMES.items():
        assert type(policies.make_policy(name)) is cls and cls.name == name


def test_policy_files_are_loaded_by_their_kind(tmp_path):
    """The loader registry is keyed by the file's ``kind``; an SB3 entry names its module, so
    loading a recurrent-PPO file never imports Stable-Baselines3."""
    assert policies.POLICY_KINDS == tuple(policies.POLICY_LOADERS) == ("recurrent_ppo", "sb3")
    assert isinstance(policies.POLICY_LOADERS["sb3"], str)
    module, _, func = policies.POLICY_LOADERS["sb3"].partition(":")
    assert module == "marl_vaa.algos.sb3_baselines" and func == "load_sb3_policy"
    net = policies.ActorCritic("mappo", n_agents=4, obs_dim=6, state_dim=30, hidden=8)
    path = policies.save_policy(net, tmp_path / "p.pt", meta={"obs_dim": 6})
    pol = policies.load_policy(path)
    assert isinstance(pol, policies.RecurrentPolicy) and pol.meta == {"obs_dim": 6}
    raw = torch.load(path, weights_only=True)
    assert list(raw)[:4] == ["format", "kind", "algo", "meta"] and raw["kind"] == "recurrent_ppo"


def test_a_policy_offering_an_unknown_kind_is_refused(tmp_path):
    class Odd(policies.Policy):
        def policy_file_data(self, meta):
            return {"kind": "pickle", "algo": "odd"}

    with pytest.raises(ValueError, match=r"kind 'pickle' has no loader; allowed: recurrent_ppo, sb3"):
        policies.save_policy(Odd(), tmp_path / "odd.pt")
    with pytest.raises(TypeError, match="expected ActorCritic, RecurrentPolicy or a policy with policy_file_data"):
        policies.save_policy(object(), tmp_path / "odd.pt")
    buf = io.BytesIO()
    torch.save({"format": 1, "kind": "pickle"}, buf)
    (tmp_path / "k.pt").write_bytes(buf.getvalue())
    with pytest.raises(ValueError, match=r"not a policy file \(kind 'pickle'; allowed: recurrent_ppo, sb3\)"):
        policies.load_policy(tmp_path / "k.pt")
