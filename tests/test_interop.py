"""Interoperability: SuperSuit + Stable-Baselines3 on the PettingZoo face, SB3 on the Gymnasium face,
and the runnable snippets of docs/environments.md."""
import re
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch

import marl_vaa

torch.set_num_threads(1)  # tiny tensors: extra threads only fight over the shared cores
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

ss = pytest.importorskip("supersuit")
sb3 = pytest.importorskip("stable_baselines3")

DOCS = Path(__file__).resolve().parents[1] / "docs" / "environments.md"


def _sb3_vec(max_cycles=20, copies=2):
    env = marl_vaa.parallel_env(preset="paper-8", max_cycles=max_cycles, info_oracle=False)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")


def test_supersuit_sb3_ppo_learns():
    vec = _sb3_vec()
    assert vec.num_envs == 16  # 8 UAV slots x 2 copies
    assert vec.observation_space.shape == (10,) and vec.action_space.shape == (1,)
    vec.venv.reset(seed=0)
    model = sb3.PPO("MlpPolicy", vec, n_steps=16, batch_size=32, n_epochs=1, device="cpu")
    model.learn(total_timesteps=2 * 16 * 16)  # two rollouts of 16 steps x 16 slots, two updates
    assert model.num_timesteps == 512
    obs = vec.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (16, 1) and np.isfinite(action).all()
    vec.close()


def test_supersuit_copies_need_explicit_seed():
    """Known SuperSuit pitfall (docs/environments.md): the SB3 wrapper has no seed(), and unseeded copies start identical."""
    vec = _sb3_vec()
    obs = vec.reset()
    np.testing.assert_array_equal(obs[:8], obs[8:])  # deep copies of one env: same swarm
    with pytest.raises(AttributeError):
        vec.seed(0)
    obs, _ = vec.venv.reset(seed=3)  # ConcatVecEnv seeds copy i with seed + i
    assert not np.array_equal(obs[:8], obs[8:])
    obs2, _ = vec.venv.reset(seed=3)
    np.testing.assert_array_equal(obs, obs2)


def test_supersuit_truncation_is_marked_for_bootstrapping():
    """SuperSuit's SB3 wrapper merges truncation into done; the info keeps TimeLimit.truncated and the
    terminal observation, which is what SB3's on-policy algorithms bootstrap from."""
    vec = _sb3_vec(max_cycles=3, copies=1)
    vec.reset()
    for t in range(3):
        vec.step_async(np.full((8, 1), 0.5, np.float32))
        obs, rew, done, infos = vec.step_wait()
    assert done.all()
    assert all(info.get("TimeLimit.truncated") is True for info in infos)
    assert all(info["terminal_observation"].shape == (10,) for info in infos)
    assert rew.shape == (8,) and len(set(rew.tolist())) == 1  # shared reward


def test_sb3_check_env_centralised():
    from stable_baselines3.common.env_checker import check_env

    env = gymnasium.make("marl_vaa/VAACentralised-v0", preset="paper-8", max_cycles=10, info_oracle=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "use a symmetric Box action space" advice: weights live in [0, 1]
        check_env(env.unwrapped, warn=True)
    assert env.action_space.shape == (8,)
    assert env.observation_space.shape == (env.unwrapped.core.state_dim,)


def test_sb3_ppo_on_centralised_env():
    from stable_baselines3.common.env_util import make_vec_env

    vec = make_vec_env("marl_vaa/VAACentralised-v0", n_envs=2, seed=0,
                       env_kwargs=dict(preset="paper-8", max_cycles=10, info_oracle=False))
    model = sb3.PPO("MlpPolicy", vec, n_steps=16, batch_size=32, n_epochs=1, device="cpu", seed=0)
    model.learn(total_timesteps=64)
    assert model.num_timesteps == 64


# ---------------------------------------------------------------------------- documentation snippets
def _snippets():
    text = DOCS.read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_docs_have_snippets_for_every_face():
    code = "\n".join(_snippets())
    for needle in ("marl_vaa.parallel_env(", "marl_vaa.env(", 'gymnasium.make("marl_vaa/VAACentralised-v0"',
                   "pettingzoo_env_to_vec_env_v1", "concat_vec_envs_v1", "PPO(", "SwarmVectorEnv(",
                   'info["final_obs"]', 'info["final_state"]', 'device="cuda"', "load_env_config("):
        assert needle in code, needle


@pytest.mark.parametrize("index", range(len(_snippets())))
def test_docs_snippet_runs(index, capsys):
    code = _snippets()[index]
    exec(compile(code, f"{DOCS.name}[snippet {index}]", "exec"), {"__name__": "__docs__"})
