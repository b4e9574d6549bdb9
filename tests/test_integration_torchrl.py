"""TorchRL on the swarm: PettingZooWrapper specs, rollouts across episode boundaries, a MAPPO loss.
Runs where the [torchrl] extra is installed (.ci/run makes a virtual environment for it)."""
import pytest
import torch

pytest.importorskip("torchrl", reason="TorchRL not installed: pip install 'marl-vaa[torchrl]'")
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

from torchrl.envs.utils import check_env_specs  # noqa: E402
from torchrl.objectives import ClipPPOLoss, ValueEstimators  # noqa: E402

from marl_vaa.envs.info import INFO_KEYS  # noqa: E402
from marl_vaa.integrations.torchrl import GROUP, mappo_modules, torchrl_env  # noqa: E402

torch.set_num_threads(1)
T = 5


def test_specs_and_rollout_across_episode_boundaries():
    env = torchrl_env(max_cycles=T, seed=0)  # with the amplitude oracle: every info key
    check_env_specs(env)
    td = env.rollout(3 * T - 1, break_when_any_done=False)  # auto-resets twice
    assert td.batch_size == (3 * T - 1,)
    assert td[GROUP, "observation"].shape == (3 * T - 1, 8, 10) and td["state"].shape[-1] == 62
    done = td["next", "done"].squeeze(-1)
    assert done.nonzero().squeeze(-1).tolist() == [T - 1, 2 * T - 1]
    assert td["next", "truncated"].squeeze(-1).tolist() == done.tolist()
    assert set(td["next", GROUP, "info"].keys()) == set(INFO_KEYS)
    flag = td["next", GROUP, "info", "TimeLimit.truncated"]
    assert torch.equal(flag.bool(), done[:, None].expand(-1, 8))
    # after each boundary the new episode starts at t/T = 0
    assert td["state"][[0, T, 2 * T], -1].tolist() == [0.0, 0.0, 0.0]
    assert td["next", "state"][[T - 1, 2 * T - 1], -1].tolist() == [1.0, 1.0]


def test_mappo_loss_trains():
    torch.manual_seed(0)
    env = torchrl_env(max_cycles=T, info_oracle=False, seed=0)
    actor, critic = mappo_modules(env, hidden=32)
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=0.2, entropy_coeff=1e-3,
                       normalize_advantage=False)
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"), sample_log_prob=(GROUP, "action_log_prob"),
                  value=(GROUP, "state_value"), done=(GROUP, "done"), terminated=(GROUP, "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    opt = torch.optim.Adam(loss.parameters(), 1e-3)
    before = [p.detach().clone() for p in loss.parameters()]
    for _ in range(3):
        with torch.no_grad():
            td = env.rollout(2 * T + 2, policy=actor, break_when_any_done=False)
            loss.value_estimator(td, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
        a = td[GROUP, "action"]
        assert ((a >= 0) & (a <= 1)).all()
        out = loss(td)
        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        assert torch.isfinite(total)
        opt.zero_grad()
        total.backward()
        opt.step()
    assert td["advantage"].shape == (2 * T + 2, 8, 1)
    assert all(not torch.equal(b, p) for b, p in zip(before, loss.parameters()))
