"""One recurrent PPO, two wirings, trained on the batched core (CleanRL-style: read top to bottom).

Wirings:
- ``mappo``: one LSTM actor shared by all UAVs over each UAV's *local* observation (decentralised
  execution), and a centralised LSTM critic over the global state. Actor rows R = N, action dim 1.
- ``ppo_la`` (the paper's PPO-LA): one centralised LSTM actor over the global state choosing all
  N weights, and an LSTM critic over the same state. Actor rows R = 1, action dim N.

Every PPO detail is here: rollout storage [T, B, R, ...]; Beta policy (weights live in [0, 1]
with no clipping bias); hidden states reset with the done flag from *before* each step;
time-limit truncation bootstraps r_t += gamma * V(final state); GAE(lambda); advantage
normalisation; value normalisation (running mean/var of returns); clipped policy loss; clipped
Huber value loss; entropy bonus; gradient clipping; Adam with constant / linear / KL-adaptive
step size. BPTT runs over fixed chunks of ``bptt_chunk`` steps starting from the hidden states
stored during the rollout (the reference MAPPO's choice: whole 200-step episodes would need
rollouts of >= 200 steps per update, and chunks of 10 give many more independent sequences per
batch; stored states make the chunk start exact for the rollout's own parameters).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..physics.beam import recovery_fraction

WIRINGS = ("mappo", "ppo_la")  #: the recurrent algorithms (``train.RECURRENT_ALGOS`` reads this registry)
LR_SCHEDULES = ("constant", "linear", "kl_adaptive")


@dataclass
class PPOConfig:
    """Hyperparameters of recurrent PPO (units: env steps, seconds)."""

    wiring: str = "mappo"
    num_envs: int = 32  #: parallel swarms B
    rollout_steps: int = 50  #: T steps per env per update
    total_env_steps: int = 400_000  #: cap on environment transitions (B x T per update)
    max_wall_time_s: float = 840.0  #: cap on wall time
    gamma: float = 0.95
    gae_lambda: float = 0.95
    lr: float = 5e-4
    lr_schedule: str = "constant"
    target_kl: float = 0.02  #: for kl_adaptive
    epochs: int = 10
    minibatches: int = 1
    bptt_chunk: int = 10
    clip_coef: float = 0.2
    value_clip: float = 0.2
    vf_coef: float = 1.0
    ent_coef: float = 0.001
    max_grad_norm: float = 0.5
    huber_delta: float = 10.0
    hidden: int = 64
    value_norm: bool = True
    adv_norm: bool = True
    oracle_every: int = 10  #: compute the oracle D every k rollout steps (for beam/recovery_fraction)

    def validate(self) -> "PPOConfig":
        """Raise ValueError naming the bad hyperparameter and its allowed range."""
        if self.wiring not in WIRINGS:
            raise ValueError(f"unknown wiring {self.wiring!r}; allowed: {', '.join(WIRINGS)}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"unknown lr_schedule {self.lr_schedule!r}; allowed: {', '.join(LR_SCHEDULES)}")
        ints = dict(num_envs=1, rollout_steps=1, total_env_steps=1, epochs=1, minibatches=1, bptt_chunk=1, hidden=1,
                    oracle_every=1)
        for k, lo in ints.items():
            v = getattr(self, k)
            if not isinstance(v, int) or isinstance(v, bool) or v < lo:
                raise ValueError(f"{k} must be an integer >= {lo}, got {v!r}")
        if self.rollout_steps % self.bptt_chunk:
            raise ValueError(f"rollout_steps ({self.rollout_steps}) must be a multiple of bptt_chunk ({self.bptt_chunk})")
        n_chunks = self.num_envs * self.rollout_steps // self.bptt_chunk
        if self.minibatches > n_chunks:
            raise ValueError(f"minibatches ({self.minibatches}) must be <= the number of BPTT chunks ({n_chunks})")
        for k in ("gamma", "gae_lambda"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0):
                raise ValueError(f"{k} must be in [0, 1] (a number), got {v!r}")
        for k in ("value_norm", "adv_norm"):
            if not isinstance(getattr(self, k), bool):
                raise ValueError(f"{k} must be true or false, got {getattr(self, k)!r}")
        for k in ("lr", "clip_coef", "max_grad_norm", "huber_delta", "max_wall_time_s", "target_kl"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 and math.isfinite(v)):
                raise ValueError(f"{k} must be a finite number > 0, got {v!r}")
        if self.lr > 1.0:
            raise ValueError(f"lr must be in (0, 1], got {self.lr!r}")
        for k in ("value_clip", "vf_coef", "ent_coef"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and v >= 0 and math.isfinite(v)):
                raise ValueError(f"{k} must be a finite number >= 0, got {v!r}")
        return self


# ---------------------------------------------------------------------- networks
def _layer(i: int, o: int, std: float = math.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.zeros_(lin.bias)
    return lin


class RecurrentNet(nn.Module):
    """MLP encoder -> LSTM -> linear head, run over [T, M, in] with per-step episode-start masks."""

    def __init__(self, in_dim: int, out_dim: int, hidden: int, head_std: float):
        super().__init__()
        self.encoder = nn.Sequential(_layer(in_dim, hidden), nn.Tanh(), _layer(hidden, hidden), nn.Tanh())
        self.lstm = nn.LSTM(hidden, hidden)
        for name, p in self.lstm.named_parameters():
            if "bias" in name:
                nn.init.zeros_(p)
            else:
                nn.init.orthogonal_(p, 1.0)
        self.head = _layer(hidden, out_dim, head_std)
        self.hidden = hidden

    def initial_state(self, m: int, device) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero (h, c), each [1, M, hidden]."""
        z = torch.zeros(1, m, self.hidden, device=device)
        return z, z.clone()

    def forward(self, x: torch.Tensor, hc: tuple, starts: torch.Tensor):
        """x [T, M, in], hc ([1, M, H], [1, M, H]), starts [T, M] (1 where an episode starts at t).

        The hidden state is zeroed *before* processing step t when an episode starts at t.
        Returns (out [T, M, out], new hc).
        """
        z = self.encoder(x)
        h, c = hc
        outs = []
        for t in range(x.shape[0]):
            keep = (1.0 - starts[t]).view(1, -1, 1)
            y, (h, c) = self.lstm(z[t : t + 1], (h * keep, c * keep))
            outs.append(y)
        return self.head(torch.cat(outs, 0)), (h, c)


def beta_dist(out: torch.Tensor) -> torch.distributions.Beta:
    """Beta(alpha, beta) with alpha, beta = 1 + softplus(.) (unimodal) from a head output [..., 2A]."""
    a, b = out.chunk(2, dim=-1)
    return torch.distributions.Beta(1.0 + F.softplus(a), 1.0 + F.softplus(b))


class ActorCritic(nn.Module):
    """The two recurrent networks of one wiring. Actor rows R and action dim A depend on the wiring."""

    def __init__(self, wiring: str, n_agents: int, obs_dim: int, state_dim: int, hidden: int):
        super().__init__()
        self.wiring, self.n_agents = wiring, n_agents
        self.rows, self.act_dim = (n_agents, 1) if wiring == "mappo" else (1, n_agents)
        actor_in = obs_dim if wiring == "mappo" else state_dim
        self.actor = RecurrentNet(actor_in, 2 * self.act_dim, hidden, head_std=0.01)
        self.critic = RecurrentNet(state_dim, 1, hidden, head_std=1.0)

    def actor_input(self, obs: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """[B, R, in]: local observations per UAV (mappo) or the global state (ppo_la)."""
        return obs if self.wiring == "mappo" else state.unsqueeze(1)

    def to_weights(self, action: torch.Tensor) -> torch.Tensor:
        """[B, R, A] actions -> [B, N] weights."""
        return action.reshape(action.shape[0], self.n_agents)


# ---------------------------------------------------------------------- value normalisation
class RunningNorm(nn.Module):
    """Running mean/variance of value targets (the reference MAPPO's ValueNorm, without debiasing)."""

    def __init__(self, beta: float = 0.99999):
        super().__init__()
        self.beta = beta
        self.register_buffer("mean", torch.zeros(()))
        self.register_buffer("mean_sq", torch.ones(()))
        self.register_buffer("count", torch.zeros(()))

    def update(self, x: torch.Tensor) -> None:
        n = x.numel()
        tot = self.count + n
        self.mean.copy_((self.mean * self.count + x.sum()) / tot)
        self.mean_sq.copy_((self.mean_sq * self.count + (x * x).sum()) / tot)
        self.count.copy_(torch.clamp(tot, max=1e7))

    @property
    def std(self) -> torch.Tensor:
        return torch.sqrt(torch.clamp(self.mean_sq - self.mean**2, min=1e-4))

    def normalize(self, x):
        return (x - self.mean) / self.std

    def denormalize(self, x):
        return x * self.std + self.mean


# ---------------------------------------------------------------------- GAE
def compute_gae(rewards, values, dones, next_value, gamma: float, lam: float):
    """GAE(lambda) over a rollout. rewards, values, dones [T, B]; next_value [B] -> (advantages, returns).

    ``dones[t]`` = 1 if the episode ended at step t (terminated, or truncated with the bootstrap
    already folded into ``rewards[t]``); no value flows across it.
    """
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(T)):
        nxt = next_value if t == T - 1 else values[t + 1]
        nonterminal = 1.0 - dones[t]
        delta = rewards[t] + gamma * nxt * nonterminal - values[t]
        last = delta + gamma * lam * nonterminal * last
        adv[t] = last
    return adv, adv + values


# ---------------------------------------------------------------------- the learner
class RecurrentPPO:
    """Recurrent PPO on a :class:`~marl_vaa.envs.SwarmVectorEnv`. ``update()`` = one rollout + learning."""

    def __init__(self, env, cfg: PPOConfig, seed: int = 0, device=None):
        self.env, self.cfg = env, cfg.validate()
        self.device = torch.device(device) if device is not None else env.device
        torch.manual_seed(seed)
        self.net = ActorCritic(cfg.wiring, env.n_agents, env.obs_dim, env.state_dim, cfg.hidden).to(self.device)
        self.value_norm = RunningNorm().to(self.device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, eps=1e-5)
        self.lr = cfg.lr
        B, R = env.num_envs, self.net.rows
        self.obs, self.state, _ = env.reset(seed=seed)
        self.starts = torch.ones(B, device=self.device)  # an episode starts at the next step
        self.actor_hc = self.net.actor.initial_state(B * R, self.device)
        self.critic_hc = self.net.critic.initial_state(B, self.device)
        self.global_step = 0
        self.updates = 0
        self.episode_returns = torch.zeros(B, device=self.device)

    # -------------------------------------------------------------- rollout
    @torch.no_grad()
    def rollout(self) -> dict:
        """Collect T steps from all B envs. Returns the storage dict and rollout statistics."""
        cfg, env, net = self.cfg, self.env, self.net
        T, B, R, A = cfg.rollout_steps, env.num_envs, net.rows, net.act_dim
        dev = self.device
        s = {
            "actor_in": torch.zeros(T, B, R, self.net.actor.encoder[0].in_features, device=dev),
            "state": torch.zeros(T, B, env.state_dim, device=dev),
            "actions": torch.zeros(T, B, R, A, device=dev),
            "logp": torch.zeros(T, B, R, device=dev),
            "values": torch.zeros(T, B, device=dev),
            "rewards": torch.zeros(T, B, device=dev),
            "dones": torch.zeros(T, B, device=dev),
            "starts": torch.zeros(T, B, device=dev),
            "actor_h": torch.zeros(T, 1, B * R, net.actor.hidden, device=dev),
            "actor_c": torch.zeros(T, 1, B * R, net.actor.hidden, device=dev),
            "critic_h": torch.zeros(T, 1, B, net.critic.hidden, device=dev),
            "critic_c": torch.zeros(T, 1, B, net.critic.hidden, device=dev),
        }
        stats = {"D_dB": [], "M_dB": [], "static_D_dB": [], "oracle_D_dB": [], "oracle_static_D_dB": [],
                 "oracle_policy_D_dB": [], "episode_returns": []}
        for t in range(T):
            x = net.actor_input(self.obs, self.state)
            s["actor_in"][t], s["state"][t], s["starts"][t] = x, self.state, self.starts
            s["actor_h"][t], s["actor_c"][t] = self.actor_hc
            s["critic_h"][t], s["critic_c"][t] = self.critic_hc
            actor_starts = self.starts.repeat_interleave(R)
            out, self.actor_hc = net.actor(x.reshape(1, B * R, -1), self.actor_hc, actor_starts.view(1, -1))
            dist = beta_dist(out[0].view(B, R, 2 * A))
            action = dist.sample().clamp(1e-6, 1 - 1e-6)
            v, self.critic_hc = net.critic(self.state.unsqueeze(0), self.critic_hc, self.starts.view(1, -1))
            if t % cfg.oracle_every == 0:
                oracle_db = env.core.oracle_D_dB()
            obs, state, reward, term, trunc, info = env.step(net.to_weights(action))
            if t % cfg.oracle_every == 0:
                stats["oracle_D_dB"].append(oracle_db.mean())
                stats["oracle_policy_D_dB"].append(info["D_dB"].mean())
                stats["oracle_static_D_dB"].append(info["static_D_dB"].mean())
            reward = reward.to(dev).float()
            self.episode_returns += reward
            done = (term | trunc).float()
            if bool(trunc.any()):  # time limit: bootstrap from the value of the final state
                v_final, _ = net.critic(info["final_state"].unsqueeze(0).float(), self.critic_hc,
                                        torch.zeros(1, B, device=dev))
                v_final = self.value_norm.denormalize(v_final[0, :, 0]) if cfg.value_norm else v_final[0, :, 0]
                reward = reward + cfg.gamma * v_final * (trunc & ~term).float()
                stats["episode_returns"].extend(self.episode_returns[trunc].tolist())
                self.episode_returns[trunc] = 0.0
            s["actions"][t], s["logp"][t] = action, dist.log_prob(action).sum(-1)
            s["values"][t] = v[0, :, 0]
            s["rewards"][t], s["dones"][t] = reward, done
            stats["D_dB"].append(info["D_dB"].mean())
            stats["M_dB"].append(info["M_dB"].mean())
            stats["static_D_dB"].append(info["static_D_dB"].mean())
            self.obs, self.state, self.starts = obs.float(), state.float(), done
            self.global_step += B
        v_next, _ = net.critic(self.state.unsqueeze(0), self.critic_hc, self.starts.view(1, -1))
        s["next_value"] = v_next[0, :, 0]
        return s, stats

    # -------------------------------------------------------------- learning
    def learn(self, s: dict) -> dict:
        """PPO epochs over BPTT chunks of the rollout. Returns loss statistics."""
        cfg, net = self.cfg, self.net
        T, B = s["rewards"].shape
        R, A, L = net.rows, net.act_dim, cfg.bptt_chunk
        norm = self.value_norm
        values = norm.denormalize(s["values"]) if cfg.value_norm else s["values"]
        next_value = norm.denormalize(s["next_value"]) if cfg.value_norm else s["next_value"]
        adv, returns = compute_gae(s["rewards"], values, s["dones"], next_value, cfg.gamma, cfg.gae_lambda)
        if cfg.value_norm:
            norm.update(returns)
            target = norm.normalize(returns)
            old_v = norm.normalize(values)  # old predictions in the updated normalisation
        else:
            target, old_v = returns, s["values"]
        if cfg.adv_norm:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)

        # chunk c covers steps [k L, (k+1) L) of env b; index chunks as (k, b)
        K = T // L

        def chunks(x):  # [T, B, ...] -> [L, K*B, ...]
            return x.reshape(K, L, B, *x.shape[2:]).transpose(0, 1).reshape(L, K * B, *x.shape[2:])

        c_actor_in, c_actions, c_logp = chunks(s["actor_in"]), chunks(s["actions"]), chunks(s["logp"])
        c_state, c_starts = chunks(s["state"]), chunks(s["starts"])
        c_adv, c_target, c_oldv = chunks(adv), chunks(target), chunks(old_v)
        # hidden states at chunk starts: actor [K, 1, B*R, H] -> [1, K*B*R, H]
        a_h = s["actor_h"][::L].reshape(K, B * R, -1).reshape(1, K * B * R, -1)
        a_c = s["actor_c"][::L].reshape(K, B * R, -1).reshape(1, K * B * R, -1)
        v_h = s["critic_h"][::L].reshape(1, K * B, -1)
        v_c = s["critic_c"][::L].reshape(1, K * B, -1)

        n_chunks = K * B
        mb = n_chunks // cfg.minibatches
        log = {"policy_loss": [], "value_loss": [], "entropy": [], "approx_kl": [], "clipfrac": []}
        for epoch in range(cfg.epochs):
            perm = torch.randperm(n_chunks, device=self.device)
            for start in range(0, mb * cfg.minibatches, mb):
                idx = perm[start : start + mb]
                ridx = (idx.unsqueeze(1) * R + torch.arange(R, device=self.device)).reshape(-1)  # actor rows
                x = c_actor_in[:, idx].reshape(L, mb * R, -1)
                starts_r = c_starts[:, idx].repeat_interleave(R, dim=1)
                out, _ = net.actor(x, (a_h[:, ridx], a_c[:, ridx]), starts_r)
                dist = beta_dist(out.view(L, mb, R, 2 * A))
                logp = dist.log_prob(c_actions[:, idx]).sum(-1)  # [L, mb, R]
                entropy = dist.entropy().sum(-1)
                ratio = torch.exp(logp - c_logp[:, idx])
                a = c_adv[:, idx].unsqueeze(-1)  # shared reward: one advantage for all rows
                pg = -torch.min(ratio * a, ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef) * a).mean()
                v, _ = net.critic(c_state[:, idx], (v_h[:, idx], v_c[:, idx]), c_starts[:, idx])
                v = v[..., 0]
                tgt, vold = c_target[:, idx], c_oldv[:, idx]
                v_clip = vold + (v - vold).clamp(-cfg.value_clip, cfg.value_clip)
                huber = lambda d: F.huber_loss(d, torch.zeros_like(d), delta=cfg.huber_delta, reduction="none")
                v_loss = torch.max(huber(v - tgt), huber(v_clip - tgt)).mean() if cfg.value_clip > 0 else huber(v - tgt).mean()
                ent = entropy.mean()
                loss = pg + cfg.vf_coef * v_loss - cfg.ent_coef * ent
                self.opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(net.parameters(), cfg.max_grad_norm)
                self.opt.step()
                with torch.no_grad():
                    logr = logp - c_logp[:, idx]
                    kl = ((torch.exp(logr) - 1) - logr).mean()
                    log["policy_loss"].append(pg.detach())
                    log["value_loss"].append(v_loss.detach())
                    log["entropy"].append(ent.detach())
                    log["approx_kl"].append(kl)
                    log["clipfrac"].append(((ratio - 1).abs() > cfg.clip_coef).float().mean())
        # KL between the rollout policy and the updated one over the whole batch (drives kl_adaptive)
        with torch.no_grad():
            x = c_actor_in.reshape(L, n_chunks * R, -1)
            out, _ = net.actor(x, (a_h, a_c), c_starts.repeat_interleave(R, dim=1))
            logr = beta_dist(out.view(L, n_chunks, R, 2 * A)).log_prob(c_actions).sum(-1) - c_logp
            final_kl = float(((torch.exp(logr) - 1) - logr).mean())
        if cfg.lr_schedule == "kl_adaptive":
            if final_kl > 2.0 * cfg.target_kl:
                self.lr = max(self.lr / 1.5, 1e-6)
            elif final_kl < 0.5 * cfg.target_kl:
                self.lr = min(self.lr * 1.5, 1e-2)
            self._set_lr(self.lr)
        stats = {k: float(torch.stack(v).mean()) for k, v in log.items()}
        stats["approx_kl"] = final_kl
        return stats

    def _set_lr(self, lr: float) -> None:
        for g in self.opt.param_groups:
            g["lr"] = lr

    def update(self) -> dict:
        """One rollout and one learning phase; returns statistics for logging."""
        cfg = self.cfg
        if cfg.lr_schedule == "linear":
            frac = 1.0 - self.global_step / cfg.total_env_steps
            self.lr = cfg.lr * max(frac, 0.0)
            self._set_lr(self.lr)
        storage, stats = self.rollout()
        losses = self.learn(storage)
        self.updates += 1
        out = {k: float(torch.stack(v).mean()) for k, v in stats.items() if v and k != "episode_returns"}
        if stats["episode_returns"]:
            out["episodic_return"] = sum(stats["episode_returns"]) / len(stats["episode_returns"])
        out["reward_mean"] = float(storage["rewards"].mean())
        if "oracle_D_dB" in out:
            out["recovery_fraction"] = recovery_fraction(out["oracle_policy_D_dB"], out["oracle_static_D_dB"],
                                                         out["oracle_D_dB"])
        out.update({f"loss/{k}": v for k, v in losses.items()})
        out["learning_rate"] = self.lr
        return out

    # -------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """Everything needed to continue exactly: networks, optimiser, normaliser, env, RNG, hidden states."""
        return {
            "net": self.net.state_dict(), "opt": self.opt.state_dict(), "value_norm": self.value_norm.state_dict(),
            "env": self.env, "obs": self.obs, "state": self.state, "starts": self.starts,
            "actor_hc": self.actor_hc, "critic_hc": self.critic_hc, "global_step": self.global_step,
            "updates": self.updates, "lr": self.lr, "episode_returns": self.episode_returns,
            "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
        }

    def load_state_dict(self, d: dict) -> None:
        self.net.load_state_dict(d["net"])
        self.opt.load_state_dict(d["opt"])
        self.value_norm.load_state_dict(d["value_norm"])
        self.env = d["env"]
        for k in ("obs", "state", "starts", "actor_hc", "critic_hc", "global_step", "updates", "lr", "episode_returns"):
            setattr(self, k, d[k])
        torch.set_rng_state(d["torch_rng"])
        if d.get("cuda_rng") is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(d["cuda_rng"])


# ---------------------------------------------------------------------- policy for evaluation
class RecurrentPolicy:
    """A trained actor for evaluation: deterministic (Beta mean) or sampled weights, one hidden state per env."""

    def __init__(self, net: ActorCritic, deterministic: bool = True):
        self.net = net.eval()
        self.name = net.wiring
        self.decentralised = net.wiring == "mappo"
        self.deterministic = deterministic
        self.hc = None

    def reset(self, n_envs: int, device="cpu") -> None:
        self.hc = self.net.actor.initial_state(n_envs * self.net.rows, device)
        self.device = device

    @torch.no_grad()
    def act(self, obs: torch.Tensor, state: torch.Tensor, core, starts: torch.Tensor) -> torch.Tensor:
        """Weights [B, N] from local observations [B, N, D] / global state [B, S]."""
        x = self.net.actor_input(obs.float(), state.float())
        B, R = x.shape[0], self.net.rows
        if self.hc is None or self.hc[0].shape[1] != B * R:
            self.reset(B, x.device)
        st = starts.float().repeat_interleave(R).view(1, -1)
        out, self.hc = self.net.actor(x.reshape(1, B * R, -1), self.hc, st)
        dist = beta_dist(out[0].view(B, R, -1))
        a = dist.mean if self.deterministic else dist.sample()
        return self.net.to_weights(a)
