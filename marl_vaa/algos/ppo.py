"""One recurrent PPO, two wirings, trained on the batched core (CleanRL-style: read top to bottom).

Wirings (the networks are in :mod:`.networks`):
- ``mappo``: one LSTM actor shared by all UAVs over each UAV's *local* observation (decentralised
  execution), and a centralised LSTM critic over the global state. Actor rows R = N, action dim 1.
- ``ppo_la`` (the paper's PPO-LA): one centralised LSTM actor over the global state choosing all
  N weights, and an LSTM critic over the same state. Actor rows R = 1, action dim N. With
  ``actor: shared`` the centralised actor is one per-UAV head over each UAV's state row and a
  permutation-invariant swarm summary (R = N, action dim 1).

Ablation switches (``PPOConfig``): ``recurrent: false`` (an MLP of the same width instead of the
LSTMs), ``critic: local`` (IPPO: a value per UAV over its own row, C = N critic rows, one advantage
per UAV), ``wind_input: zeros`` (no shared wind estimate in the actor's input), ``obs_norm: true``
(inputs standardised by running per-feature statistics, updated after each learning phase),
``aux_phasor`` > 0 (an auxiliary loss: a head on the actor's features regresses each UAV's true phasor
over the hold the action is scored on, sum_k a_k exp(j delta_ik) as (Re, Im), rotated with ``shared: phasor``
by the swarm's true phase or, ``aux_phasor_frame: estimate``, by the UAV's shared estimate of it: a target
only the simulator knows, used in training only, as the centralised critic is; its conditional mean given
the UAV's history is what a filter of the noisy estimates computes, and max(0, Re) of the target is the
clairvoyant weight, docs/policies.md); ``aux_phasor_net: predictor`` fits that target with a separate recurrent
predictor whose prediction the actor reads as two more inputs (the policy's gradient stops at the prediction, and the
predictor's gradient is clipped apart from the rest), instead of a head on the actor's own features; with it,
``actor_prior: prediction`` centres the actor's Beta on the prediction's weight max(0, Re), the rules' form, which the
policy gradient then corrects; ``aux_phasor_until`` stops the regression after that many env steps (a predictor is
then frozen).

Every PPO detail is here: rollout storage [T, B, R, ...]; Beta policy (weights live in [0, 1]
with no clipping bias); hidden states reset with the done flag from *before* each step;
time-limit truncation bootstraps r_t += gamma * V(final state); GAE(lambda); advantage
normalisation; value normalisation (running mean/var of returns); clipped policy loss; clipped
Huber value loss; entropy bonus; gradient clipping; Adam with constant / linear / KL-adaptive
step size. BPTT runs over fixed chunks of ``bptt_chunk`` steps starting from the hidden states
stored during the rollout (the reference MAPPO's choice: whole 200-step episodes would need
rollouts of >= 200 steps per update, and chunks of 10 give many more independent sequences per
batch; stored states make the chunk start exact for the rollout's own parameters).

Seeded runs: the same config and seed give the same numbers on CPU. The Beta log-probability and
entropy come from :func:`.networks.beta_log_prob_entropy` (one set of lgamma/digamma terms, an
analytic gradient), equal to torch.distributions' to float rounding, so runs of versions before it
repeat the same learning curve in env steps but not the same digits (docs/performance.md shows both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..artifacts import restore_rng_state, rng_state
from ..core import HOLD_PHASOR_FRAMES
from ..physics.beam import off_fraction, recovery_fraction
from .networks import (ACTOR_PRIORS, ACTORS, AUX_NETS, AUX_ROWS_MESSAGE, CONCENTRATION_MESSAGE, CRITICS, POOLS,
                       PREDICTOR_MESSAGE, PRIOR_MESSAGE, WIND_INPUTS, ActorCritic, RecurrentNet, beta_dist,
                       beta_log_prob, beta_log_prob_entropy, beta_params, beta_std, check_action_margin,
                       check_prior_concentration, check_window, per_uav_dim)

# the networks live in .networks, re-exported here
__all__ = ["WIRINGS", "LR_SCHEDULES", "PREDICTOR_INPUTS", "SCHEDULE_ORIGINS", "PPOConfig", "predictor_drop",
           "check_aux_frame", "check_schedule", "schedule_value", "RunningNorm", "bptt_chunks", "compute_gae",
           "RecurrentPPO", "RecurrentPolicy", "ActorCritic", "RecurrentNet", "beta_dist"]

WIRINGS = ("mappo", "ppo_la")  #: the recurrent algorithms (``train.RECURRENT_ALGOS`` reads this registry)
LR_SCHEDULES = ("constant", "linear", "kl_adaptive")
PREDICTOR_INPUTS = ("all", "no_weight")  #: what a separate predictor reads (``aux_predictor_input``)
SCHEDULE_ORIGINS = ("start", "policy")  #: where ``sidelobe_weight_schedule`` counts env steps from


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
    actor: str = "flat"  #: ppo_la only: "flat" (the paper's PPO-LA) or "shared" (one per-UAV head + swarm summary)
    critic: str = "centralised"  #: "centralised" (global state) or "local" (each UAV's own row: IPPO)
    recurrent: bool = True  #: LSTM memory; false: an MLP of the same width (no recurrent state)
    #: K >= 2: the memory is the last K inputs of the episode read at once by an MLP, in place of the LSTM; 0: no window
    window: int = 0
    #: m: weight = clip((1 + 2m) a - m, 0, 1) of the Beta action a, so exact 0 and 1 are reachable; 0: weight = a
    action_margin: float = 0.0
    pool: str = "mean"  #: swarm summary of the shared actor: "mean" or "attention"
    wind_input: str = "observed"  #: the shared wind estimate in the actor's input: "observed" or "zeros"
    obs_norm: bool = False  #: standardise actor and critic inputs by running per-feature statistics
    #: weight of the auxiliary loss: the actor's features regress each UAV's true phasor over the hold (mean
    #: squared error of (Re, Im)); 0: no auxiliary head. Needs one actor row per UAV (mappo, ppo_la actor: shared)
    aux_phasor: float = 0.0
    #: with shared: phasor, the frame of that target: "swarm" (rotated by the swarm's true phase over the hold, so
    #: max(0, Re) is clairvoyant_consensus's weight) or "estimate" (rotated by the UAV's shared estimate psi_hat_i
    #: it observes, so the filtered expectation's max(0, Re) is kalman_consensus_rule's weight)
    aux_phasor_frame: str = "swarm"
    #: where that regression lives: "head" (a linear head on the actor's features, which the regression shapes) or
    #: "predictor" (a separate recurrent network of the same width over the actor's input, its (Re, Im) prediction
    #: joined to the actor's input, detached; mappo only)
    aux_phasor_net: str = "head"
    #: with aux_phasor_net: predictor, "prediction" centres the actor's Beta on the predictor's weight max(0, Re z_hat)
    #: (an untrained actor acts as that rule; the head moves the mean's logit away from it); "none": the head alone
    actor_prior: str = "none"
    #: with actor_prior: prediction, a factor c >= 1 on the centred Beta's concentration: the untrained actor's
    #: weights spread about 1/sqrt(c) as widely around the rule's weight (1: a Beta std of about 0.11), so the
    #: policy starts at a sharp copy of the rule (and each update, bounded by the clip, moves its mean less far)
    prior_concentration: float = 1.0
    #: env steps after which the auxiliary regression stops: its loss leaves the update, so a predictor's parameters
    #: are frozen from then on (the actor, centred on it or reading it, then learns against a fixed filter) and a
    #: head's trunk is shaped by the policy and value losses alone; null: the regression runs throughout
    aux_phasor_until: Optional[int] = None
    #: env steps at the start of training whose learning phases fit the predictor alone (aux_phasor_net:
    #: predictor): ``epochs`` passes of its regression over each rollout in ``aux_pretrain_minibatches``
    #: minibatches of UAV rows, no policy or value loss, so the policy starts learning against a filter already
    #: fitted on that many env steps (counted in the budget); 0: the regression runs beside the policy from the start
    aux_phasor_pretrain: int = 0
    #: minibatches of UAV rows per pretraining epoch (more, smaller gradient steps on the same rollout)
    aux_pretrain_minibatches: int = 8
    #: the predictor's input (aux_phasor_net: predictor): "all" (the actor's whole row) or "no_weight" (without the
    #: UAV's own weight, the one column the policy sets: the target does not depend on it, and a frozen predictor
    #: that reads it sees its input move whenever the policy does); the policy always reads every column
    aux_predictor_input: str = "all"
    #: M's weight w in the training reward as [[env_steps, w], ...]: piecewise linear in env steps, constant before
    #: the first and after the last point (e.g. [[100000, 1.0], [200000, 0.0]]: shaped by M, then D alone);
    #: null: the env's ``sidelobe_weight`` throughout. Evaluation always scores w = 1.
    sidelobe_weight_schedule: Optional[list] = None
    #: where that schedule's env steps count from: "start" (of training) or "policy" (the end of
    #: ``aux_phasor_pretrain``, where the policy starts learning; the weight holds its first value until then), so
    #: one schedule shapes the policy alike with or without a pretraining phase
    sidelobe_schedule_from: str = "start"

    def validate(self) -> "PPOConfig":
        """Raise ValueError naming the bad hyperparameter and its allowed range."""
        if self.wiring not in WIRINGS:
            raise ValueError(f"unknown wiring {self.wiring!r}; allowed: {', '.join(WIRINGS)}")
        for k, allowed in (("actor", ACTORS), ("critic", CRITICS), ("pool", POOLS), ("wind_input", WIND_INPUTS),
                           ("aux_phasor_frame", HOLD_PHASOR_FRAMES), ("aux_phasor_net", AUX_NETS),
                           ("actor_prior", ACTOR_PRIORS)):
            if getattr(self, k) not in allowed:
                raise ValueError(f"unknown {k} {getattr(self, k)!r}; allowed: {', '.join(allowed)}")
        if self.wiring == "mappo" and self.actor != "flat":
            raise ValueError(f"actor {self.actor!r} applies to ppo_la only (mappo's actor is always one network "
                             "shared by the UAVs over their local rows); allowed for mappo: flat (the default)")
        if self.wiring == "ppo_la" and self.actor == "flat" and self.critic == "local":
            raise ValueError("critic 'local' needs one actor row per UAV: mappo, or ppo_la with actor: shared; "
                             "allowed for the flat ppo_la actor: centralised")
        if not isinstance(self.recurrent, bool):
            raise ValueError(f"recurrent must be true or false, got {self.recurrent!r}")
        check_window(self.window)
        check_action_margin(self.action_margin)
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
        for k in ("value_norm", "adv_norm", "obs_norm"):
            if not isinstance(getattr(self, k), bool):
                raise ValueError(f"{k} must be true or false, got {getattr(self, k)!r}")
        for k in ("lr", "clip_coef", "max_grad_norm", "huber_delta", "max_wall_time_s", "target_kl"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 and math.isfinite(v)):
                raise ValueError(f"{k} must be a finite number > 0, got {v!r}")
        if self.lr > 1.0:
            raise ValueError(f"lr must be in (0, 1], got {self.lr!r}")
        if self.aux_phasor and self.wiring == "ppo_la" and self.actor == "flat":
            raise ValueError(AUX_ROWS_MESSAGE)
        for k in ("value_clip", "vf_coef", "ent_coef", "aux_phasor"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0 and math.isfinite(v)):
                raise ValueError(f"{k} must be a finite number >= 0, got {v!r}")
        if self.aux_phasor_net == "predictor" and not (self.aux_phasor > 0 and self.wiring == "mappo"):
            raise ValueError(f"{PREDICTOR_MESSAGE}, got wiring {self.wiring} with aux_phasor {self.aux_phasor}")
        if self.actor_prior == "prediction" and self.aux_phasor_net != "predictor":
            raise ValueError(f"{PRIOR_MESSAGE}, got aux_phasor_net {self.aux_phasor_net}")
        check_prior_concentration(self.prior_concentration)
        if self.prior_concentration != 1.0 and self.actor_prior != "prediction":
            raise ValueError(f"{CONCENTRATION_MESSAGE}, got actor_prior {self.actor_prior}")
        u = self.aux_phasor_until
        if u is not None and (not isinstance(u, int) or isinstance(u, bool) or u < 0 or not self.aux_phasor):
            raise ValueError(f"aux_phasor_until stops the auxiliary regression after that many env steps: allowed "
                             f"null or an integer >= 0 with aux_phasor > 0, got {u!r} with aux_phasor {self.aux_phasor}")
        for k in ("aux_phasor_pretrain", "aux_pretrain_minibatches"):
            v = getattr(self, k)
            if not isinstance(v, int) or isinstance(v, bool) or v < (k == "aux_pretrain_minibatches"):
                raise ValueError(f"{k} must be an integer >= {int(k == 'aux_pretrain_minibatches')}, got {v!r}")
        p = self.aux_phasor_pretrain
        if p and self.aux_phasor_net != "predictor":
            raise ValueError(f"aux_phasor_pretrain fits a separate predictor before the policy learns: allowed 0, or "
                             f"an integer > 0 with aux_phasor_net: predictor, got {p} with aux_phasor_net "
                             f"{self.aux_phasor_net}")
        if p and p >= self.total_env_steps:
            raise ValueError(f"aux_phasor_pretrain ({p}) must be below total_env_steps ({self.total_env_steps}): "
                             f"the policy learns only after it")
        if p and u is not None and u < p:
            raise ValueError(f"aux_phasor_until ({u}) stops the regression before aux_phasor_pretrain ({p}) ends: "
                             f"allowed null or an integer >= {p}")
        if self.aux_predictor_input not in PREDICTOR_INPUTS:
            raise ValueError(f"unknown aux_predictor_input {self.aux_predictor_input!r}; allowed: "
                             f"{', '.join(PREDICTOR_INPUTS)}")
        if self.aux_predictor_input != "all" and self.aux_phasor_net != "predictor":
            raise ValueError(f"aux_predictor_input {self.aux_predictor_input!r} chooses a separate predictor's input: "
                             f"allowed with aux_phasor_net: predictor, got aux_phasor_net {self.aux_phasor_net}")
        if self.sidelobe_weight_schedule is not None:
            check_schedule(self.sidelobe_weight_schedule, "sidelobe_weight_schedule")
        if self.sidelobe_schedule_from not in SCHEDULE_ORIGINS:
            raise ValueError(f"unknown sidelobe_schedule_from {self.sidelobe_schedule_from!r}; allowed: "
                             f"{', '.join(SCHEDULE_ORIGINS)}")
        return self

    def sidelobe_weight_at(self, env_steps: int) -> Optional[float]:
        """M's weight in the training reward (linear) after ``env_steps`` of training under
        ``sidelobe_weight_schedule`` counted from ``sidelobe_schedule_from``; None without a schedule."""
        if self.sidelobe_weight_schedule is None:
            return None
        origin = self.aux_phasor_pretrain if self.sidelobe_schedule_from == "policy" else 0
        return schedule_value(self.sidelobe_weight_schedule, env_steps - origin)


def predictor_drop(cfg: PPOConfig, feature_names: tuple) -> tuple:
    """The actor-input columns a separate predictor leaves out under ``aux_predictor_input``: () or the index of
    the UAV's own ``weight`` column among ``feature_names`` (the local observation's)."""
    if cfg.aux_predictor_input == "all":
        return ()
    if "weight" not in feature_names:
        raise ValueError(f"aux_predictor_input 'no_weight' leaves out the UAV's own weight, which this observation "
                         f"lacks (columns: {', '.join(feature_names)}); allowed: all")
    return (feature_names.index("weight"),)


def check_aux_frame(cfg: PPOConfig, env_config) -> None:
    """Raise ValueError where ``aux_phasor_frame: estimate`` meets an env without the shared phasor (there is no
    psi_hat to rotate by)."""
    if cfg.aux_phasor_frame == "estimate" and env_config.shared != "phasor":
        raise ValueError(f"aux_phasor_frame 'estimate' rotates the target by the shared phasor's phase, which "
                         f"shared={env_config.shared!r} does not give the UAVs; allowed with it: swarm (the default), "
                         f"or set env shared: phasor")


def check_schedule(points, name: str) -> None:
    """Raise ValueError unless ``points`` is a non-empty list of [env_steps, value] pairs, env steps integers
    >= 0 strictly increasing, values finite numbers >= 0."""
    allowed = (f"{name} must be a non-empty list of [env_steps, value] pairs (env steps integers >= 0, strictly "
               "increasing; values finite numbers >= 0)")
    if not isinstance(points, (list, tuple)) or not points:
        raise ValueError(f"{allowed}, got {points!r}")
    last = -1
    for p in points:
        ok = isinstance(p, (list, tuple)) and len(p) == 2
        x, v = (p[0], p[1]) if ok else (None, None)
        ok = ok and isinstance(x, int) and not isinstance(x, bool) and x > last
        ok = ok and isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
        if not ok:
            raise ValueError(f"{allowed}, got {points!r}")
        last = x


def schedule_value(points, env_steps: int) -> float:
    """The piecewise-linear value of ``points`` [[env_steps, value], ...] at ``env_steps`` (constant outside)."""
    if env_steps <= points[0][0]:
        return float(points[0][1])
    for (x0, v0), (x1, v1) in zip(points[:-1], points[1:]):
        if env_steps <= x1:
            return float(v0 + (v1 - v0) * (env_steps - x0) / (x1 - x0))
    return float(points[-1][1])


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


def bptt_chunks(x: torch.Tensor, chunk: int) -> torch.Tensor:
    """Rollout storage [T, B, ...] -> [L, K*B, ...]: K = T / L chunks of L = ``chunk`` steps per env, chunk
    (k, b) covering steps [k L, (k+1) L) of env b."""
    T, B, L = x.shape[0], x.shape[1], chunk
    K = T // L
    return x.reshape(K, L, B, *x.shape[2:]).transpose(0, 1).reshape(L, K * B, *x.shape[2:])


# ---------------------------------------------------------------------- the learner
class RecurrentPPO:
    """Recurrent PPO on a :class:`~marl_vaa.envs.SwarmVectorEnv`. ``update()`` = one rollout + learning."""

    def __init__(self, env, cfg: PPOConfig, seed: int = 0, device=None):
        self.env, self.cfg = env, cfg.validate()
        self.device = torch.device(device) if device is not None else env.device
        torch.manual_seed(seed)
        self.net = ActorCritic(cfg.wiring, env.n_agents, env.obs_dim, env.state_dim, cfg.hidden, actor=cfg.actor,
                               critic=cfg.critic, recurrent=cfg.recurrent, pool=cfg.pool, wind_input=cfg.wind_input,
                               per_uav_dim=per_uav_dim(env.core.feature_names()),
                               obs_norm=cfg.obs_norm, window=cfg.window,
                               action_margin=cfg.action_margin, aux_phasor=cfg.aux_phasor > 0,
                               aux_net=cfg.aux_phasor_net, actor_prior=cfg.actor_prior,
                               prior_concentration=cfg.prior_concentration,
                               predictor_drop=predictor_drop(cfg, env.core.feature_names())).to(self.device)
        check_aux_frame(cfg, env.core.config)
        self._record_target(env.core)
        self.per_uav_reward = env.core.config.agent_reward == "difference"  # learn each UAV's own reward
        if self.per_uav_reward and self.net.critic_rows != env.n_agents:
            raise ValueError(f"agent_reward: difference gives each UAV its own reward, which needs one value per UAV: "
                             f"allowed: wiring mappo with critic: local; got wiring {cfg.wiring} with critic: "
                             f"{cfg.critic}")
        self.value_norm = RunningNorm().to(self.device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, eps=1e-5, foreach=True)
        self.lr = cfg.lr
        B, R, C = env.num_envs, self.net.rows, self.net.critic_rows
        self.obs, self.state, _ = env.reset(seed=seed)
        self.starts = torch.ones(B, device=self.device)  # an episode starts at the next step
        self.actor_hc = self.net.actor.initial_state(B * R, self.device)
        self.critic_hc = self.net.critic.initial_state(B * C, self.device)
        self.global_step = 0
        self.updates = 0
        self.episode_returns = torch.zeros(B, device=self.device)

    # -------------------------------------------------------------- rollout
    @torch.no_grad()
    def rollout(self) -> dict:
        """Collect T steps from all B envs. Returns the storage dict and rollout statistics."""
        cfg, env, net = self.cfg, self.env, self.net
        T, B, R, A, C = cfg.rollout_steps, env.num_envs, net.rows, net.act_dim, net.critic_rows
        L, K = cfg.bptt_chunk, cfg.rollout_steps // cfg.bptt_chunk
        dev = self.device
        s = {
            "actor_in": torch.zeros(T, B, R, net.actor.in_dim, device=dev),
            "critic_in": torch.zeros(T, B, C, net.critic.in_dim, device=dev),
            "actions": torch.zeros(T, B, R, A, device=dev),
            "logp": torch.zeros(T, B, R, device=dev),
            "values": torch.zeros(T, B, C, device=dev),
            "rewards": torch.zeros(T, B, C, device=dev),  # the shared reward (plus each row's bootstrap)
            "dones": torch.zeros(T, B, device=dev),
            "starts": torch.zeros(T, B, device=dev),
            # hidden states at the BPTT chunk starts (t = 0, L, 2L, ...), where learning restarts the recurrence
            "actor_h": torch.zeros(K, 1, B * R, net.actor.state_size, device=dev),
            "actor_c": torch.zeros(K, 1, B * R, net.actor.state_size, device=dev),
            "critic_h": torch.zeros(K, 1, B * C, net.critic.state_size, device=dev),
            "critic_c": torch.zeros(K, 1, B * C, net.critic.state_size, device=dev),
        }
        if net.has_aux:  # aux_phasor: each UAV's true phasor over the hold its action is scored on
            s["aux_target"] = torch.zeros(T, B, R, 2, device=dev)
        stats = {"D_dB": [], "M_dB": [], "static_D_dB": [], "oracle_D_dB": [], "oracle_static_D_dB": [],
                 "oracle_policy_D_dB": [], "episode_returns": [], "swarm_reward": [], "off_fraction": []}
        for t in range(T):
            x = net.actor_input(self.obs, self.state)
            xc = net.critic_input(self.obs, self.state)
            s["actor_in"][t], s["critic_in"][t], s["starts"][t] = x, xc, self.starts
            if t % L == 0:
                s["actor_h"][t // L], s["actor_c"][t // L] = self.actor_hc
                s["critic_h"][t // L], s["critic_c"][t // L] = self.critic_hc
            out, self.actor_hc = net.actor(x.reshape(1, B * R, -1), self.actor_hc,
                                           self.starts.repeat_interleave(R).view(1, -1))
            alpha, beta = beta_params(out[0].view(B, R, 2 * A))
            action = torch.distributions.Beta(alpha, beta, validate_args=False).sample().clamp(1e-6, 1 - 1e-6)
            # UAVs the deterministic policy (the Beta mean, as evaluated and saved) switches off
            stats["off_fraction"].append(off_fraction(net.to_weights(alpha / (alpha + beta))).mean())
            v, self.critic_hc = net.critic(xc.reshape(1, B * C, -1), self.critic_hc,
                                           self.starts.repeat_interleave(C).view(1, -1))
            if t % cfg.oracle_every == 0:
                oracle_db = env.core.oracle_D_dB()
            obs, state, reward, term, trunc, info = env.step(net.to_weights(action))
            if net.has_aux:
                s["aux_target"][t] = env.core.hold_phasor.to(dev).float()
            if t % cfg.oracle_every == 0:
                stats["oracle_D_dB"].append(oracle_db.mean())
                stats["oracle_policy_D_dB"].append(info["D_dB"].mean())
                stats["oracle_static_D_dB"].append(info["static_D_dB"].mean())
            swarm_reward = reward.to(dev).float()
            self.episode_returns += swarm_reward
            if self.per_uav_reward:  # each UAV's own reward, one per critic row
                stats["swarm_reward"].append(swarm_reward.mean())
                reward = info["agent_rewards"].to(dev).float()
            else:  # the shared reward, per critic row
                reward = swarm_reward.unsqueeze(-1).expand(B, C)
            done = (term | trunc).float()
            if bool(trunc.any()):  # time limit: bootstrap from the value of the final state
                xf = net.critic_input(info["final_obs"].float(), info["final_state"].float())
                v_final, _ = net.critic(xf.reshape(1, B * C, -1), self.critic_hc, torch.zeros(1, B * C, device=dev))
                v_final = v_final[0, :, 0].view(B, C)
                v_final = self.value_norm.denormalize(v_final) if cfg.value_norm else v_final
                reward = reward + cfg.gamma * v_final * (trunc & ~term).float().unsqueeze(-1)
                stats["episode_returns"].extend(self.episode_returns[trunc].tolist())
                self.episode_returns[trunc] = 0.0
            s["actions"][t], s["logp"][t] = action, beta_log_prob(alpha, beta, action).sum(-1)
            s["values"][t] = v[0, :, 0].view(B, C)
            s["rewards"][t], s["dones"][t] = reward, done
            stats["D_dB"].append(info["D_dB"].mean())
            stats["M_dB"].append(info["M_dB"].mean())
            stats["static_D_dB"].append(info["static_D_dB"].mean())
            self.obs, self.state, self.starts = obs.float(), state.float(), done
            self.global_step += B
        if not bool(torch.isfinite(s["logp"]).all()):  # one check per rollout (the Beta skips per-step validation)
            raise ValueError("RecurrentPPO: the policy's Beta parameters are not finite (training diverged); "
                             "allowed: finite network outputs; try a smaller lr or max_grad_norm")
        xc = net.critic_input(self.obs, self.state)
        v_next, _ = net.critic(xc.reshape(1, B * C, -1), self.critic_hc, self.starts.repeat_interleave(C).view(1, -1))
        s["next_value"] = v_next[0, :, 0].view(B, C)
        return s, stats

    # -------------------------------------------------------------- learning
    def learn(self, s: dict) -> dict:
        """PPO epochs over BPTT chunks of the rollout (or, within ``aux_phasor_pretrain``, the predictor's
        regression alone). Returns loss statistics."""
        cfg, net = self.cfg, self.net
        if self.global_step <= cfg.aux_phasor_pretrain:
            return self.fit_predictor(s)
        T, B, C = s["rewards"].shape
        R, A, L = net.rows, net.act_dim, cfg.bptt_chunk
        norm = self.value_norm
        values = norm.denormalize(s["values"]) if cfg.value_norm else s["values"]  # [T, B, C]
        next_value = norm.denormalize(s["next_value"]) if cfg.value_norm else s["next_value"]
        adv, returns = compute_gae(s["rewards"], values, s["dones"].unsqueeze(-1), next_value, cfg.gamma,
                                   cfg.gae_lambda)
        explained_var = float(1.0 - (returns - values).var() / returns.var().clamp_min(1e-8))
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
        chunks = lambda x: bptt_chunks(x, L)  # noqa: E731  [T, B, ...] -> [L, K*B, ...]

        def rows_of(idx, n):  # chunk indices [mb] -> their n rows each in the flattened [K*B*n] order
            return (idx.unsqueeze(1) * n + torch.arange(n, device=self.device)).reshape(-1)

        c_actor_in, c_actions, c_logp = chunks(s["actor_in"]), chunks(s["actions"]), chunks(s["logp"])
        c_critic_in, c_starts = chunks(s["critic_in"]), chunks(s["starts"])
        c_adv, c_target, c_oldv = chunks(adv), chunks(target), chunks(old_v)  # [L, K*B, C]
        # hidden states at chunk starts: actor [K, 1, B*R, S] -> [1, K*B*R, S]; critic likewise with C rows
        Sa, Sc = net.actor.state_size, net.critic.state_size  # 0 without recurrence
        a_h = s["actor_h"].reshape(1, K * B * R, Sa)
        a_c = s["actor_c"].reshape(1, K * B * R, Sa)
        v_h = s["critic_h"].reshape(1, K * B * C, Sc)
        v_c = s["critic_c"].reshape(1, K * B * C, Sc)

        n_chunks = K * B
        mb = n_chunks // cfg.minibatches
        log = {"policy_loss": [], "value_loss": [], "entropy": [], "approx_kl": [], "clipfrac": [], "action_std": []}
        aux = net.has_aux
        # aux_phasor_until: past it the regression is measured (aux_r2) but leaves the loss, so no gradient reaches
        # a predictor (Adam skips parameters without one: frozen, not decaying on its moments)
        fit_aux = aux and (cfg.aux_phasor_until is None or self.global_step <= cfg.aux_phasor_until)
        if aux:
            c_aux = chunks(s["aux_target"])  # [L, K*B, R, 2]
            aux_var = float(s["aux_target"].var(dim=(0, 1, 2)).sum().clamp_min(1e-12))  # of the targets, (Re, Im)
            log.update({"aux_loss": [], "aux_r2": []})
        groups = net.grad_groups()  # clipped apart (the predictor's from the rest)
        for epoch in range(cfg.epochs):
            perm = torch.randperm(n_chunks, device=self.device)
            for start in range(0, mb * cfg.minibatches, mb):
                if cfg.minibatches > 1:
                    idx = perm[start : start + mb]
                    ridx, cidx = rows_of(idx, R), rows_of(idx, C)
                else:  # one minibatch is the whole batch: its order changes nothing, so no gathers (copies)
                    idx = ridx = cidx = slice(None)
                x = c_actor_in[:, idx].reshape(L, mb * R, -1)
                out, _, aux_out = net.actor_forward(x, (a_h[:, ridx], a_c[:, ridx]),
                                                    c_starts[:, idx].repeat_interleave(R, dim=1))
                alpha, beta = beta_params(out.view(L, mb, R, 2 * A))
                logp, entropy = beta_log_prob_entropy(alpha, beta, c_actions[:, idx])
                logp, entropy = logp.sum(-1), entropy.sum(-1)  # [L, mb, R]
                ratio = torch.exp(logp - c_logp[:, idx])
                a = c_adv[:, idx]  # [L, mb, C]: one advantage for all rows (C = 1) or one per UAV (local critic)
                pg = -torch.min(ratio * a, ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef) * a).mean()
                xc = c_critic_in[:, idx].reshape(L, mb * C, -1)
                v, _ = net.critic(xc, (v_h[:, cidx], v_c[:, cidx]), c_starts[:, idx].repeat_interleave(C, dim=1))
                v = v[..., 0].view(L, mb, C)
                tgt, vold = c_target[:, idx], c_oldv[:, idx]
                v_clip = vold + (v - vold).clamp(-cfg.value_clip, cfg.value_clip)
                huber = lambda d: F.huber_loss(d, torch.zeros_like(d), delta=cfg.huber_delta, reduction="none")
                v_loss = torch.max(huber(v - tgt), huber(v_clip - tgt)).mean() if cfg.value_clip > 0 else huber(v - tgt).mean()
                ent = entropy.mean()
                loss = pg + cfg.vf_coef * v_loss - cfg.ent_coef * ent
                if aux:  # squared error summed over (Re, Im), averaged over steps and UAVs
                    aux_loss = (aux_out.view(L, mb, R, 2) - c_aux[:, idx]).pow(2).sum(-1).mean()
                    if fit_aux:
                        loss = loss + cfg.aux_phasor * aux_loss
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                for group in groups:
                    nn.utils.clip_grad_norm_(group, cfg.max_grad_norm, foreach=True)
                self.opt.step()
                with torch.no_grad():
                    logr = logp - c_logp[:, idx]
                    kl = ((torch.exp(logr) - 1) - logr).mean()
                    log["policy_loss"].append(pg.detach())
                    log["value_loss"].append(v_loss.detach())
                    log["entropy"].append(ent.detach())
                    log["approx_kl"].append(kl)
                    log["clipfrac"].append(((ratio - 1).abs() > cfg.clip_coef).float().mean())
                    log["action_std"].append(beta_std(alpha, beta).mean())  # mean per-weight Beta std
                    if aux:  # the head's (or predictor's) fit: 1 - its squared error / the targets' variance
                        log["aux_loss"].append(aux_loss.detach())
                        log["aux_r2"].append(1.0 - aux_loss.detach() / aux_var)
        if cfg.lr_schedule == "kl_adaptive":
            # KL between the rollout policy and the updated one over the whole batch (one more actor pass)
            with torch.no_grad():
                x = c_actor_in.reshape(L, n_chunks * R, -1)
                out, _ = net.actor(x, (a_h, a_c), c_starts.repeat_interleave(R, dim=1))
                logr = beta_log_prob(*beta_params(out.view(L, n_chunks, R, 2 * A)), c_actions).sum(-1) - c_logp
                final_kl = float(((torch.exp(logr) - 1) - logr).mean())
            if final_kl > 2.0 * cfg.target_kl:
                self.lr = max(self.lr / 1.5, 1e-6)
            elif final_kl < 0.5 * cfg.target_kl:
                self.lr = min(self.lr * 1.5, 1e-2)
            self._set_lr(self.lr)
        # obs_norm: this rollout's inputs enter the statistics only now, so its stored log-probabilities and
        # hidden states stay those of the normalisation they were computed with
        net.update_input_norms(s["actor_in"], s["critic_in"])
        stats = {k: float(torch.stack(v).mean()) for k, v in log.items()}
        stats["explained_variance"] = explained_var
        # kl_adaptive: the whole-batch KL after the last step; otherwise the last epoch's minibatch KLs
        stats["approx_kl"] = final_kl if cfg.lr_schedule == "kl_adaptive" else float(
            torch.stack(log["approx_kl"][-cfg.minibatches:]).mean())
        return stats

    def fit_predictor(self, s: dict) -> dict:
        """``epochs`` passes of the predictor's regression alone over the rollout's BPTT chunks, split by UAV row
        into ``aux_pretrain_minibatches`` (no policy or value loss: the pretraining phase of
        ``aux_phasor_pretrain``). Returns the fit's statistics (``aux_loss``, ``aux_r2``)."""
        cfg, net = self.cfg, self.net
        L, R = cfg.bptt_chunk, net.rows
        x = bptt_chunks(s["actor_in"], L)  # [L, K*B, R, in]
        n = x.shape[1] * R
        x = x.reshape(L, n, -1)
        y = bptt_chunks(s["aux_target"], L).reshape(L, n, 2)
        starts = bptt_chunks(s["starts"], L).repeat_interleave(R, dim=1)
        h, c = (s[k].reshape(1, n, net.actor.state_size) for k in ("actor_h", "actor_c"))
        aux_var = float(s["aux_target"].var(dim=(0, 1, 2)).sum().clamp_min(1e-12))
        params = list(net.actor.predictor.parameters())
        losses = []
        for epoch in range(cfg.epochs):
            for part in torch.randperm(n, device=self.device).chunk(cfg.aux_pretrain_minibatches):
                pred = net.actor.predict(x[:, part], (h[:, part], c[:, part]), starts[:, part])
                loss = (pred - y[:, part]).pow(2).sum(-1).mean()
                self.opt.zero_grad(set_to_none=True)
                loss.backward()  # only the predictor's parameters get a gradient: Adam steps no other
                nn.utils.clip_grad_norm_(params, cfg.max_grad_norm, foreach=True)
                self.opt.step()
                losses.append(loss.detach())
        net.update_input_norms(s["actor_in"], s["critic_in"])
        last = torch.stack(losses[-cfg.aux_pretrain_minibatches:]).mean()  # the last epoch's fit
        return {"aux_loss": float(last), "aux_r2": 1.0 - float(last) / aux_var}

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
        if cfg.sidelobe_weight_schedule is not None:
            self.env.set_sidelobe_weight(cfg.sidelobe_weight_at(self.global_step))
        storage, stats = self.rollout()
        losses = self.learn(storage)
        self.updates += 1
        swarm_reward = stats.pop("swarm_reward")
        out = {k: float(torch.stack(v).mean()) for k, v in stats.items() if v and k != "episode_returns"}
        if stats["episode_returns"]:
            out["episodic_return"] = sum(stats["episode_returns"]) / len(stats["episode_returns"])
        # the swarm's reward (with agent_reward: difference the stored rewards are each UAV's own)
        out["reward_mean"] = float(torch.stack(swarm_reward).mean()) if self.per_uav_reward else float(
            storage["rewards"].mean())
        if "oracle_D_dB" in out:
            out["recovery_fraction"] = recovery_fraction(out["oracle_policy_D_dB"], out["oracle_static_D_dB"],
                                                         out["oracle_D_dB"])
        out.update({f"loss/{k}": v for k, v in losses.items()})
        out["learning_rate"] = self.lr
        if cfg.sidelobe_weight_schedule is not None:  # M's weight in this update's reward
            out["sidelobe_weight"] = float(self.env.core.config.sidelobe_weight)
        return out

    # -------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """Everything needed to continue exactly: networks, optimiser, normaliser, env, RNG, hidden states."""
        return {
            "net": self.net.state_dict(), "opt": self.opt.state_dict(), "value_norm": self.value_norm.state_dict(),
            "env": self.env, "obs": self.obs, "state": self.state, "starts": self.starts,
            "actor_hc": self.actor_hc, "critic_hc": self.critic_hc, "global_step": self.global_step,
            "updates": self.updates, "lr": self.lr, "episode_returns": self.episode_returns, **rng_state(),
        }

    def _record_target(self, core) -> None:
        """Ask ``core`` to record the auxiliary target (``aux_phasor`` > 0) in the configured frame every step."""
        core.record_hold_phasor = self.cfg.aux_phasor > 0
        core.hold_phasor_frame = self.cfg.aux_phasor_frame

    def load_state_dict(self, d: dict) -> None:
        self.net.load_state_dict(d["net"])
        self.opt.load_state_dict(d["opt"])
        self.value_norm.load_state_dict(d["value_norm"])
        own_weight = self.env.core.config.sidelobe_weight  # the env config's M weight (the env built for this run)
        self.env = d["env"]
        self._record_target(self.env.core)  # the checkpoint's core may predate these settings
        if self.cfg.sidelobe_weight_schedule is None:  # a branch that drops a schedule: the env's own weight again
            self.env.set_sidelobe_weight(own_weight)
        for k in ("obs", "state", "starts", "actor_hc", "critic_hc", "global_step", "updates", "lr", "episode_returns"):
            setattr(self, k, d[k])
        restore_rng_state(d)


# ---------------------------------------------------------------------- policy for evaluation
class RecurrentPolicy:
    """A trained actor for evaluation: deterministic (Beta mean) or sampled weights, one hidden state per env.
    ``env_config``: the EnvConfig it was trained on, kept as ``meta["env"]`` (as a loaded policy's) so that
    evaluation checks its input frames against the scenario's."""

    def __init__(self, net: ActorCritic, deterministic: bool = True, env_config=None):
        self.net = net.eval()
        if env_config is not None:
            self.meta = {"env": env_config.to_dict()}
        self.name = net.wiring
        self.decentralised = net.wiring == "mappo"
        self.deterministic = deterministic
        self.hc = None
        self.last_dist = None  #: the Beta of the last step's actions, [B, R, A] (for diagnostics)

    def reset(self, n_envs: int, device="cpu") -> None:
        self.hc = self.net.actor.initial_state(n_envs * self.net.rows, device)
        self.device = device

    def step_rows(self, obs: torch.Tensor, state: torch.Tensor, starts: torch.Tensor):
        """The actor's rows for one step: (x [1, B*R, in], starts [1, B*R], B, R); (re)sizes the hidden state."""
        x = self.net.actor_input(obs.float(), state.float())
        B, R = x.shape[0], self.net.rows
        if self.hc is None or self.hc[0].shape[1] != B * R:
            self.reset(B, x.device)
        return x.reshape(1, B * R, -1), starts.float().repeat_interleave(R).view(1, -1), B, R

    @torch.no_grad()
    def act(self, obs: torch.Tensor, state: torch.Tensor, core, starts: torch.Tensor) -> torch.Tensor:
        """Weights [B, N] from local observations [B, N, D] / global state [B, S]."""
        x, st, B, R = self.step_rows(obs, state, starts)
        out, self.hc = self.net.actor(x, self.hc, st)
        self.last_dist = dist = beta_dist(out[0].view(B, R, -1))
        a = dist.mean if self.deterministic else dist.sample()
        return self.net.to_weights(a)
