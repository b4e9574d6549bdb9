"""BenchMARL on the swarm: task classes for the presets and a tiny MAPPO run. Runs where the
[benchmarl] extra is installed (.ci/run makes a virtual environment for it: BenchMARL pins an older
torchrl than the [torchrl] extra)."""
import json

import pytest
import torch

pytest.importorskip("benchmarl", reason="BenchMARL not installed: pip install 'marl-vaa[benchmarl]'")
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

from benchmarl.algorithms import MappoConfig  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models.mlp import MlpConfig  # noqa: E402

from marl_vaa.integrations.benchmarl import SwarmTask, swarm_task  # noqa: E402

torch.set_num_threads(1)


@pytest.mark.parametrize("preset, n", [("paper-8", 8), ("paper-16", 16)])
def test_task_of_each_preset(preset, n):
    task = swarm_task(preset, max_cycles=7, info_oracle=False)
    env = task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()
    assert task.max_steps(env) == 7 and len(task.group_map(env)["agents"]) == n
    assert task.state_spec(env)["state"].shape[-1] == env.observation_spec["state"].shape[-1]
    assert set(task.observation_spec(env)["agents"].keys()) == {"observation"}
    assert "TimeLimit.truncated" in task.info_spec(env)["agents", "info"].keys()
    td = env.rollout(9, break_when_any_done=False)  # across one episode boundary
    assert td["next", "done"].squeeze(-1).nonzero().squeeze(-1).tolist() == [6]
    discrete = task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")()
    assert discrete.full_action_spec["agents", "action"].dtype == torch.int64


def test_task_enum_and_bad_input():
    assert SwarmTask.PAPER_16.get_task({"max_cycles": 5}).config == {"preset": "paper-16", "max_cycles": 5}
    with pytest.raises(ValueError, match="unknown preset 'paper-9'"):
        swarm_task("paper-9")
    with pytest.raises(Exception, match="max_cyclez"):
        swarm_task("paper-8", max_cyclez=5)


def test_tiny_mappo_run(tmp_path):
    cfg = ExperimentConfig.get_from_yaml()
    cfg.save_folder, cfg.loggers, cfg.render, cfg.checkpoint_at_end = str(tmp_path), ["csv"], False, False
    cfg.max_n_iters, cfg.max_n_frames = 2, None
    cfg.on_policy_collected_frames_per_batch, cfg.on_policy_n_envs_per_worker = 40, 2
    cfg.on_policy_n_minibatch_iters, cfg.on_policy_minibatch_size = 1, 20
    cfg.evaluation, cfg.evaluation_interval, cfg.evaluation_episodes = True, 40, 1
    exp = Experiment(task=swarm_task("paper-8", max_cycles=10, info_oracle=False),
                     algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
                     critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=cfg)
    exp.run()
    assert exp.n_iters_performed == 2 and exp.total_frames == 80
    (result,) = tmp_path.glob("*/*.json")  # BenchMARL's results file, with the evaluation returns
    data = json.loads(result.read_text())
    assert "marl_vaa" in data and "paper_8" in data["marl_vaa"]
    scalars = {p.stem for p in tmp_path.glob("*/*/scalars/*.csv")}
    assert {"collection_agents_info_D_dB", "train_agents_loss_critic", "eval_reward_episode_reward_mean"} <= scalars
