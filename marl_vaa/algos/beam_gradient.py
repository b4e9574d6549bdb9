"""``beamgrad``: a model-based learner. The decentralised MAPPO actor trained by the gradient of the beam model.

Read top to bottom. The actor is MAPPO's (one LSTM shared by all UAVs over each UAV's local
observation, :class:`.networks.ActorCritic` with wiring ``mappo``; its critic is not used), acting with
the mean of its Beta head, which is what evaluation runs. What differs is how it learns: no policy
gradient, no value function. The excitation weights do not change where the UAVs fly, so the step's
reward is a known differentiable function of the weights once the hold's positions are known. Each
step the trainer

1. runs the actor on the UAVs' observations (their noisy estimates: the policy sees nothing new);
2. asks the core for the true positions the coming hold will fly (:meth:`SwarmCore.peek_hold_positions`,
   which does not advance it) and scores the weights on them with the same beam measurement the step
   uses (:meth:`SwarmCore.score_hold`: D and M, decision-instant or hold-interval as the config says);
3. steps the environment with the detached weights.

Every ``bptt_chunk`` steps the loss, minus the mean configured reward (``EnvConfig.reward`` with
``sidelobe_weight``) over the chunk's steps and envs, is backpropagated through the chunk's actor
steps (the LSTM's memory, truncated at the chunk start) and Adam takes one step, gradient norm
clipped. So the learner is told the beam model (the array factor and directivity, docs/model.md) and
the true positions during training, which a model-free learner is not: compare it with MAPPO as a
model-based learner, not as one more RL baseline. It is not told the wind or motion model: it still
has to predict, from its observations, where its phase goes over the hold.

Seeded runs: the same config and seed give the same numbers on CPU. Checkpoints are taken between
updates (one update = ``rollout_steps`` steps of every env), so a resumed run continues exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch

from ..core import beam_reward
from ..artifacts import restore_rng_state, rng_state
from ..physics.beam import off_fraction, recovery_fraction
from .networks import WIND_INPUTS, ActorCritic, beta_params, check_action_margin, check_window, per_uav_dim

__all__ = ["BeamGradConfig", "BeamGradient"]

LR_SCHEDULES = ("constant", "linear")


@dataclass
class BeamGradConfig:
    """Hyperparameters of the beam-gradient learner (units: env steps, seconds)."""

    num_envs: int = 32  #: parallel swarms B
    rollout_steps: int = 50  #: T steps per env per update (logging and checkpoint granularity)
    total_env_steps: int = 200_000  #: cap on environment transitions (B x T per update)
    max_wall_time_s: float = 1800.0  #: cap on wall time
    bptt_chunk: int = 10  #: steps per gradient step: the loss is backpropagated through this many actor steps
    lr: float = 1e-3  #: Adam step size
    lr_schedule: str = "constant"  #: "constant" or "linear" (to 0 at total_env_steps)
    max_grad_norm: float = 1.0  #: gradient-norm clip per gradient step
    hidden: int = 64  #: width of the actor's encoder and LSTM
    recurrent: bool = True  #: LSTM memory; false: an MLP of the same width
    window: int = 0  #: K >= 2: the memory is the last K inputs read at once by an MLP (in place of the LSTM)
    action_margin: float = 0.0  #: m: weight = clip((1 + 2m) mean - m, 0, 1) of the Beta mean (as mappo's)
    wind_input: str = "observed"  #: the shared wind estimate in the actor's input: "observed" or "zeros"
    oracle_every: int = 25  #: compute the oracle D every k steps (for beam/recovery_fraction in the logs)
    wiring: str = "mappo"  #: the actor's wiring (fixed: the decentralised MAPPO actor)

    def validate(self) -> "BeamGradConfig":
        """Raise ValueError naming the bad hyperparameter and its allowed range."""
        if self.wiring != "mappo":
            raise ValueError(f"beamgrad trains the decentralised mappo actor; wiring must be mappo, got {self.wiring!r}")
        for k in ("num_envs", "rollout_steps", "total_env_steps", "bptt_chunk", "hidden", "oracle_every"):
            v = getattr(self, k)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{k} must be an integer >= 1, got {v!r}")
        if self.rollout_steps % self.bptt_chunk:
            raise ValueError(f"rollout_steps ({self.rollout_steps}) must be a multiple of bptt_chunk ({self.bptt_chunk})")
        for k in ("lr", "max_grad_norm", "max_wall_time_s"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 and math.isfinite(v)):
                raise ValueError(f"{k} must be a finite number > 0, got {v!r}")
        if self.lr > 1.0:
            raise ValueError(f"lr must be in (0, 1], got {self.lr!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"unknown lr_schedule {self.lr_schedule!r}; allowed: {', '.join(LR_SCHEDULES)}")
        if not isinstance(self.recurrent, bool):
            raise ValueError(f"recurrent must be true or false, got {self.recurrent!r}")
        check_window(self.window)
        check_action_margin(self.action_margin)
        if self.wind_input not in WIND_INPUTS:
            raise ValueError(f"unknown wind_input {self.wind_input!r}; allowed: {', '.join(WIND_INPUTS)}")
        return self

    @classmethod
    def keys(cls) -> list[str]:
        """The hyperparameter names a config's ``train:`` block may set."""
        return sorted(f.name for f in fields(cls) if f.name != "wiring")


class BeamGradient:
    """The beam-gradient learner on a :class:`~marl_vaa.envs.SwarmVectorEnv`. ``update()`` = ``rollout_steps``
    steps of every env with a gradient step every ``bptt_chunk`` of them."""

    def __init__(self, env, cfg: BeamGradConfig, seed: int = 0, device=None):
        self.env, self.cfg = env, cfg.validate()
        self.device = torch.device(device) if device is not None else env.device
        torch.manual_seed(seed)
        self.net = ActorCritic("mappo", env.n_agents, env.obs_dim, env.state_dim, cfg.hidden,
                               recurrent=cfg.recurrent, wind_input=cfg.wind_input, window=cfg.window,
                               action_margin=cfg.action_margin,
                               per_uav_dim=per_uav_dim(env.core.feature_names())).to(self.device)
        self.opt = torch.optim.Adam(self.net.actor.parameters(), lr=cfg.lr, eps=1e-5, foreach=True)
        self.lr = cfg.lr
        B, R = env.num_envs, self.net.rows
        self.obs, self.state, _ = env.reset(seed=seed)
        self.starts = torch.ones(B, device=self.device)  # an episode starts at the next step
        self.actor_hc = self.net.actor.initial_state(B * R, self.device)
        self.global_step = 0
        self.updates = 0
        self.episode_returns = torch.zeros(B, device=self.device)

    def weights(self) -> torch.Tensor:
        """Weights [B, N] of the actor for the current observations (differentiable; advances ``actor_hc``)."""
        net, B, R = self.net, self.env.num_envs, self.net.rows
        x = net.actor_input(self.obs, self.state)
        out, self.actor_hc = net.actor(x.reshape(1, B * R, -1), self.actor_hc,
                                       self.starts.repeat_interleave(R).view(1, -1))
        alpha, beta = beta_params(out[0].view(B, R, -1))
        return net.to_weights(alpha / (alpha + beta))  # the Beta mean, as evaluation acts

    def update(self) -> dict:
        """``rollout_steps`` steps of every env, one gradient step per ``bptt_chunk``; returns statistics."""
        cfg, env, core = self.cfg, self.env, self.env.core
        if cfg.lr_schedule == "linear":
            self.lr = cfg.lr * max(1.0 - self.global_step / cfg.total_env_steps, 0.0)
            for g in self.opt.param_groups:
                g["lr"] = self.lr
        stats = {k: [] for k in ("D_dB", "M_dB", "static_D_dB", "model_reward", "grad_norm", "weight_std",
                                 "oracle_D_dB", "oracle_policy_D_dB", "oracle_static_D_dB", "off_fraction")}
        returns, rewards = [], []
        for t0 in range(0, cfg.rollout_steps, cfg.bptt_chunk):
            self.actor_hc = tuple(h.detach() for h in self.actor_hc)  # truncate the memory's gradient here
            loss = 0.0
            for t in range(t0, t0 + cfg.bptt_chunk):
                w = self.weights()
                path = None  # decision timing scores the current positions
                if core.config.beam_timing != "decision":
                    with torch.no_grad():  # the true hold the step will fly (the core does not advance)
                        path = core.peek_hold_positions()
                d_lin, m_lin = core.score_hold(w, path)
                r = beam_reward(core.config, d_lin, m_lin)
                loss = loss - r.mean() / cfg.bptt_chunk
                stats["model_reward"].append(r.detach().mean())
                stats["weight_std"].append(w.detach().std(-1).mean())
                stats["off_fraction"].append(off_fraction(w.detach()).mean())  # the weights it acts with
                w = w.detach()
                if t % cfg.oracle_every == 0:
                    oracle_db = core.oracle_D_dB()
                with torch.no_grad():
                    obs, state, reward, term, trunc, info = env.step(w)
                if t % cfg.oracle_every == 0:
                    stats["oracle_D_dB"].append(oracle_db.mean())
                    stats["oracle_policy_D_dB"].append(info["D_dB"].mean())
                    stats["oracle_static_D_dB"].append(info["static_D_dB"].mean())
                for k in ("D_dB", "M_dB", "static_D_dB"):
                    stats[k].append(info[k].mean())
                reward = reward.to(self.device).float()
                rewards.append(reward.mean())
                self.episode_returns += reward
                done = term | trunc
                if bool(done.any()):
                    returns.extend(self.episode_returns[done].tolist())
                    self.episode_returns[done] = 0.0
                self.obs, self.state, self.starts = obs.float(), state.float(), done.float()
                self.global_step += env.num_envs
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            norm = torch.nn.utils.clip_grad_norm_(self.net.actor.parameters(), cfg.max_grad_norm, foreach=True)
            if not bool(torch.isfinite(norm)):
                raise ValueError("BeamGradient: the beam gradient is not finite (training diverged); allowed: finite "
                                 "gradients; try a smaller lr or max_grad_norm")
            self.opt.step()
            stats["grad_norm"].append(norm.detach())
        self.updates += 1
        out = {k: float(torch.stack(v).mean()) for k, v in stats.items() if v}
        if returns:
            out["episodic_return"] = sum(returns) / len(returns)
        out["reward_mean"] = float(torch.stack(rewards).mean())
        if "oracle_D_dB" in out:
            out["recovery_fraction"] = recovery_fraction(out["oracle_policy_D_dB"], out["oracle_static_D_dB"],
                                                         out["oracle_D_dB"])
        out.update({f"loss/{k}": out.pop(k) for k in ("model_reward", "grad_norm", "weight_std")})
        out["learning_rate"] = self.lr
        return out

    # -------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """Everything needed to continue exactly: actor, optimiser, env, RNG, hidden states."""
        return {
            "net": self.net.state_dict(), "opt": self.opt.state_dict(), "env": self.env, "obs": self.obs,
            "state": self.state, "starts": self.starts, "actor_hc": self.actor_hc, "global_step": self.global_step,
            "updates": self.updates, "lr": self.lr, "episode_returns": self.episode_returns, **rng_state(),
        }

    def load_state_dict(self, d: dict) -> None:
        self.net.load_state_dict(d["net"])
        self.opt.load_state_dict(d["opt"])
        self.env = d["env"]
        for k in ("obs", "state", "starts", "actor_hc", "global_step", "updates", "lr", "episode_returns"):
            setattr(self, k, d[k])
        restore_rng_state(d)
