"""The one evaluation-policy interface, the non-learning reference policies and the policy file format.

Every algorithm is evaluated through the same interface (``ppo.RecurrentPolicy`` follows it too)::

    obs, state, info = venv.reset(seed)            # a SwarmVectorEnv in the *continuous* action mode
    policy.reset(B); starts = ones(B)
    while ...:
        w = policy.act(obs, state, venv.core, starts)   # weights in [0, 1], [B, N]
        obs, state, r, term, trunc, info = venv.step(w)
        starts = term | trunc

``act`` is deterministic. ``core`` gives privileged access (true positions, phases): only the
oracle policies use it; ``phase_rule`` reads it only where the observation carries no phase
features (``observation="paper"``).

Policies here: ``static`` (the calibrated weights of t = 0, no recovery), ``phase_rule`` (the
decentralised local rule w_i = max(0, cos delta_i)), ``oracle`` (the per-step amplitude optimum
for D with full knowledge: the directivity upper bound) and ``gradient_oracle`` (a per-step
optimiser of the full reward D/M with full knowledge, started from the amplitude oracle).

Policy files (``save_policy`` / ``load_policy``): one ``torch.save``'d dict for every learned
algorithm, ``{"format": 1, "kind": "recurrent_ppo" | "sb3", "algo": ..., "meta": {...}, ...}``;
recurrent PPO stores the ``ActorCritic`` constructor arguments and its ``state_dict``, SB3 stores
the model zip's bytes (self-contained; ``zip_name`` records the zip written next to it). The file's
``kind`` selects its loader in ``POLICY_LOADERS``; a policy class writes its own kind by offering
``policy_file_data()`` (as ``sb3_baselines.SB3Policy`` does).
"""

from __future__ import annotations

import copy
import importlib
import io
import math
import os
from pathlib import Path
from typing import Any, Callable, Optional, Union

import numpy as np
import torch

from ..core import beam_reward
from ..runio import atomic_write_bytes
from .ppo import ActorCritic, RecurrentPolicy

__all__ = ["Policy", "WrappedPolicy", "StaticPolicy", "PhaseRulePolicy", "OraclePolicy", "GradientOraclePolicy", "POLICY_NAMES",
           "make_policy", "save_policy", "load_policy", "retarget", "POLICY_KINDS", "POLICY_LOADERS",
           "load_recurrent_ppo", "ParallelActor", "policy_dims", "check_policy_fits"]

FORMAT_VERSION = 1


class Policy:
    """Evaluation interface: ``reset(n_envs)`` then ``act(obs [B, N, D], state [B, S], core, starts [B])``
    -> weights [B, N] in [0, 1]. ``decentralised``: UAV i's weight depends only on UAV i's observation."""

    name: str = "policy"
    decentralised: bool = False
    deterministic: bool = True

    def reset(self, n_envs: int, device="cpu") -> None:
        """Clear any recurrent state (the reference policies have none)."""
        self.n_envs, self.device = int(n_envs), device

    def act(self, obs: torch.Tensor, state: torch.Tensor, core, starts: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, decentralised={self.decentralised})"


class WrappedPolicy(Policy):
    """A policy acting through another, ``policy``: its name, ``decentralised``, ``meta`` and ``reset`` are the wrapped
    one's; a subclass alters or measures the weights [B, N] of ``policy.act`` in its own ``act``."""

    def __init__(self, policy):
        self.policy = policy
        self.name = getattr(policy, "name", str(policy))
        self.decentralised = bool(getattr(policy, "decentralised", False))
        self.meta = getattr(policy, "meta", None)
        self.deterministic = bool(getattr(policy, "deterministic", True))

    def reset(self, n_envs: int, device="cpu") -> None:
        if hasattr(self.policy, "reset"):
            self.policy.reset(n_envs, device=device)

    def act(self, obs: torch.Tensor, state: torch.Tensor, core, starts: torch.Tensor) -> torch.Tensor:
        return self.policy.act(obs, state, core, starts)


# ---------------------------------------------------------------------- reference policies
class StaticPolicy(Policy):
    """Keeps the weights calibrated at t = 0 (``core.init_weights``): what happens without recovery."""

    name = "static"
    decentralised = True  # each UAV keeps its own initial weight

    def act(self, obs, state, core, starts):
        return core.init_weights.clone()


class PhaseRulePolicy(Policy):
    """Local rule w_i = max(0, cos delta_hat_i) from each UAV's own phase-error estimate.

    delta_hat_i = core.phase_offsets(core.estimates)_i is exactly what the ``cos_delta`` feature of
    UAV i's local observation holds (observation="local"), so the rule reads it from ``obs`` and is
    decentralised: UAV i's weight depends on its own estimate, its calibrated phase and the shared
    phase centre (the centroid of the estimates) only. With observation="paper" the feature is not
    in the observation, and with phase_frame="shared" it is rotated by the shared phase: then the rule
    computes delta_hat_i from ``core.estimates`` (same values as the unrotated column).

    Kept literal: if every cos delta_hat_i of an env is < 0 all weights are 0; the core floors D at
    D_FLOOR (-30 dB) in that case rather than this policy inventing a fallback. No training.
    """

    name = "phase_rule"
    decentralised = True

    def act(self, obs, state, core, starts):
        from ..core import LOCAL_FEATURES

        if core is None or (core.config.observation == "local" and core.config.phase_frame != "shared"):
            cos_d = obs[..., LOCAL_FEATURES.index("cos_delta")]
        else:
            cos_d = torch.cos(core.phase_offsets(core.estimates))
        return cos_d.clamp_min(0.0).to(obs.dtype if core is None else core.dtype)


def _oracle_weights(core) -> torch.Tensor:
    """The amplitude-oracle weights [B, N] at the core's current true positions (physics.beam.oracle_weights)."""
    return core.oracle_weights()


class OraclePolicy(Policy):
    """Per-step amplitude optimum for D with full knowledge (true positions relative to the centroid,
    the calibrated phases, the BS direction): the directivity upper bound of amplitude-only control.
    Its D equals the step info ``oracle_D_dB``. Not decentralised (needs every UAV's true position)."""

    name = "oracle"
    decentralised = False

    def act(self, obs, state, core, starts):
        return _oracle_weights(core)


class GradientOraclePolicy(Policy):
    """Per-step optimiser of the full reward (D_lin / M_lin, i.e. D_dB - M_dB) with full knowledge.

    Starts from the amplitude-oracle weights and runs ``iters`` projected Adam steps on w in
    [0, 1]^N (clamp after each step) maximising ln D - ln M_smooth, where D is the core's closed
    form and M_smooth replaces the max over the core's sampler directions outside the main lobe by
    a log-sum-exp of the log sidelobe powers at a temperature annealed geometrically from
    ``temp_start`` to ``temp_end`` (natural-log units). ln(D/M) is monotone in both reward modes
    (ratio and dB), so one objective serves both. Every iterate is scored with the true (hard) max
    and the best is kept; finally the best iterate and the oracle weights are measured with
    ``core.instant_beam`` (the decision-instant step metric, :mod:`marl_vaa.physics.beam`) and the better
    one is returned, so its decision-instant reward is never below the oracle's. Like ``oracle`` it
    optimises the decision instant (with interval or end timing the weights are then held). It optimises
    against the *training* sampler's directions; its M on a refined or held-out sampler can be worse.
    """

    name = "gradient_oracle"
    decentralised = False

    def __init__(self, iters: int = 50, lr: float = 0.05, temp_start: float = 0.3, temp_end: float = 0.01):
        if not isinstance(iters, int) or iters < 0:
            raise ValueError(f"iters must be an integer >= 0, got {iters!r}")
        for k, v in dict(lr=lr, temp_start=temp_start, temp_end=temp_end).items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{k} must be a finite number > 0, got {v!r}")
        self.iters, self.lr, self.temp_start, self.temp_end = iters, float(lr), float(temp_start), float(temp_end)

    def act(self, obs, state, core, starts):
        w0 = _oracle_weights(core)
        if self.iters == 0:
            return w0
        with torch.enable_grad():
            w_best = self._optimise(core, w0)
        r0 = true_reward(core, w0)
        r1 = true_reward(core, w_best)
        return torch.where((r1 > r0).unsqueeze(-1), w_best, w0)

    def _optimise(self, core, w0: torch.Tensor) -> torch.Tensor:
        beam = core.beam_terms()
        w = w0.detach().clone().requires_grad_(True)
        opt = torch.optim.Adam([w], lr=self.lr)
        best_w, best_r = w0.detach().clone(), torch.full((core.B,), -math.inf, device=w0.device, dtype=w0.dtype)
        ratio = (self.temp_end / self.temp_start) ** (1.0 / max(self.iters - 1, 1))
        for it in range(self.iters + 1):
            temp = self.temp_start * ratio ** min(it, self.iters - 1)
            smooth, hard = beam.log_ratio(w, temp)
            with torch.no_grad():
                better = hard > best_r
                best_r = torch.where(better, hard, best_r)
                best_w = torch.where(better.unsqueeze(-1), w.detach(), best_w)
            if it == self.iters:
                break
            opt.zero_grad()
            (-smooth.sum()).backward()
            opt.step()
            with torch.no_grad():
                w.clamp_(0.0, 1.0)
                dead = w.amax(-1) <= 0  # all-zero: restart that env from the oracle weights
                if bool(dead.any()):
                    w[dead] = w0[dead]
        return best_w


def true_reward(core, weights: torch.Tensor) -> torch.Tensor:
    """The configured reward [B] (no action penalty: weights in [0, 1]) of ``weights`` at the decision instant,
    measured by the core's beam meter as the decision-timing step measures it."""
    with torch.no_grad():
        beam = core.instant_beam(weights.detach())
    return beam_reward(core.config, beam.D_lin, beam.M_lin)


# ---------------------------------------------------------------------- factory
#: the non-learning reference policies by name (what ``make_policy``, ``marl-vaa evaluate`` and the
#: experiment files' ``fixed_policies`` accept)
POLICY_NAMES = {"static": StaticPolicy, "phase_rule": PhaseRulePolicy, "oracle": OraclePolicy,
                "gradient_oracle": GradientOraclePolicy}
# the hand-made rules (algos.rules) and the clairvoyant references (algos.references) subclass Policy and
# are added to this registry by the package (algos/__init__.py), which every import of this module runs first


class UnknownPolicyError(ValueError):
    """A policy given by a name that is no policy's and a path where there is no file."""


def make_policy(name_or_path, **kw) -> Policy:
    """A reference policy by name (``static``, ``phase_rule``, ``oracle``, ``gradient_oracle``; ``kw``
    go to its constructor) or a saved policy file (``kw`` go to :func:`load_policy`)."""
    if isinstance(name_or_path, str) and name_or_path in POLICY_NAMES:
        return POLICY_NAMES[name_or_path](**kw)
    if isinstance(name_or_path, (str, os.PathLike)) and Path(name_or_path).is_file():
        return load_policy(name_or_path, **kw)
    raise UnknownPolicyError(f"unknown policy {str(name_or_path)!r} (not a name and no such file); allowed: "
                     f"{', '.join(POLICY_NAMES)}, a run directory holding policy.pt, or the path of a saved policy file (policy.pt)")


# ---------------------------------------------------------------------- policy files
def _plain(x: Any) -> Any:
    """Meta data as plain Python types (loadable with torch.load(weights_only=True))."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.generic,)):
        return x.item()
    if isinstance(x, torch.Tensor):
        return x.tolist()
    if isinstance(x, os.PathLike):
        return str(x)
    if x is None or isinstance(x, (bool, int, float, str, bytes)):
        return x
    return repr(x)


def _recurrent_ppo_data(policy_or_net, meta: dict) -> dict:
    net = policy_or_net if isinstance(policy_or_net, ActorCritic) else policy_or_net.net
    ctor = net.ctor_args()  # files without the newer keys (actor, critic, ...) load with their defaults
    if ctor["obs_dim"] is None:
        ctor["obs_dim"] = meta.get("obs_dim")
    return {"kind": "recurrent_ppo", "algo": net.wiring, "ctor": ctor,
            "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}}


def load_recurrent_ppo(data: dict, device="cpu", deterministic: bool = True) -> RecurrentPolicy:
    """The ``RecurrentPolicy`` of a ``recurrent_ppo`` policy-file dict (see :func:`save_policy`)."""
    net = ActorCritic(**data["ctor"]).to(device)
    net.load_state_dict(data["state_dict"])
    return RecurrentPolicy(net, deterministic=deterministic)


#: policy-file kind -> loader ``(data, device, deterministic) -> policy``: a function, or
#: ``"module:function"`` for a loader in an optional module (Stable-Baselines3 is an optional extra)
POLICY_LOADERS: dict[str, Union[Callable, str]] = {
    "recurrent_ppo": load_recurrent_ppo,
    "sb3": "marl_vaa.algos.sb3_baselines:load_sb3_policy",
}
POLICY_KINDS = tuple(POLICY_LOADERS)


def _loader(kind: str) -> Callable:
    entry = POLICY_LOADERS[kind]
    if callable(entry):
        return entry
    module, _, name = entry.partition(":")
    return getattr(importlib.import_module(module), name)


def save_policy(policy_or_net, path, meta: Optional[dict] = None) -> Path:
    """Write a policy file atomically (tmp file + os.replace). Accepts ``ppo.ActorCritic``,
    ``ppo.RecurrentPolicy`` or any policy with ``policy_file_data() -> {"kind": ..., "algo": ..., ...}``
    whose kind is in ``POLICY_LOADERS`` (``sb3_baselines.SB3Policy``). Returns the path."""
    path = Path(path)
    meta = _plain(dict(meta or {}))
    if isinstance(policy_or_net, (ActorCritic, RecurrentPolicy)):
        body = _recurrent_ppo_data(policy_or_net, meta)
    elif callable(getattr(policy_or_net, "policy_file_data", None)):
        body = dict(policy_or_net.policy_file_data(meta))
        if body.get("kind") not in POLICY_LOADERS:
            raise ValueError(f"save_policy: kind {body.get('kind')!r} has no loader; allowed: {', '.join(POLICY_KINDS)}")
    else:
        raise TypeError(f"save_policy: expected ActorCritic, RecurrentPolicy or a policy with policy_file_data(), "
                        f"got {type(policy_or_net).__name__}")
    data = {"format": FORMAT_VERSION, "kind": body.pop("kind"), "algo": body.pop("algo"), "meta": meta, **body}
    buf = io.BytesIO()
    torch.save(data, buf)
    atomic_write_bytes(path, buf.getvalue())
    return path


def load_policy(path, device="cpu", deterministic: bool = True):
    """Rebuild the evaluation policy of a file written by :func:`save_policy` (a ``RecurrentPolicy`` or an
    ``SB3Policy``), or of a run directory's ``policy.pt``; ``policy.meta`` holds the saved meta data."""
    path = Path(path)
    if path.is_dir():
        path = path / "policy.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no policy file at {path}")
    if path.suffix == ".zip" and (path.parent / "policy.pt").is_file():  # an SB3 run's own model archive
        raise ValueError(f"{path} is the Stable-Baselines3 model of its run (load it with SB3); this project's "
                         f"policy file is {path.parent / 'policy.pt'}: pass it or the run directory {path.parent}")
    from ..artifacts import load_torch_file

    data = load_torch_file(path, "policy file", map_location=device, weights_only=True)
    if not isinstance(data, dict) or data.get("kind") not in POLICY_LOADERS:
        kind = data.get("kind") if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"{path}: not a policy file (kind {kind!r}; allowed: {', '.join(POLICY_KINDS)})")
    pol = _loader(data["kind"])(data, device=device, deterministic=deterministic)
    pol.meta = data.get("meta", {})
    return pol


def retarget(policy, n_uavs: int):
    """A copy of a MAPPO policy (one shared per-UAV actor) that acts for a swarm of ``n_uavs`` UAVs.

    Only the parameter-shared decentralised actor can change swarm size: each UAV's weight depends on
    its own local observation, so the same network runs for any N (the centralised PPO-LA / SB3 actors
    have N-sized inputs and outputs). The local observation must not include the agent id one-hot,
    whose length is N; acting then fails with a shape error."""
    net = getattr(policy, "net", None)
    if net is None or getattr(net, "wiring", None) != "mappo":
        raise ValueError(f"only a MAPPO policy (one shared per-UAV actor) can run on another swarm size, got "
                         f"{getattr(policy, 'name', type(policy).__name__)}")
    if int(n_uavs) < 1:
        raise ValueError(f"n_uavs must be >= 1, got {n_uavs}")
    pol = copy.copy(policy)
    pol.net = copy.deepcopy(net)
    pol.net.n_agents = pol.net.rows = int(n_uavs)
    pol.hc = None
    return pol


def policy_dims(policy) -> Optional[dict]:
    """What a learned policy was trained for: {"n_uavs", "obs_dim" (per-UAV input, decentralised
    actors) or "state_dim" (global-state input)}; None for the non-learning policies (any swarm)."""
    net = getattr(policy, "net", None)
    if net is not None and hasattr(net, "actor"):
        first = net.actor.in_dim if net.wiring == "mappo" else net.state_dim  # ppo_la: flat or per-UAV state rows
        return {"n_uavs": int(net.n_agents), ("obs_dim" if net.wiring == "mappo" else "state_dim"): int(first)}
    model = getattr(policy, "model", None)
    if model is not None and getattr(model, "observation_space", None) is not None:
        dim = int(np.prod(model.observation_space.shape))
        return {"n_uavs": int(policy.n_agents), ("obs_dim" if getattr(policy, "decentralised", False) else "state_dim"): dim}
    return None


def check_policy_fits(policy, n_uavs: int, obs_dim: int, state_dim: int,
                      displacement_frame: Optional[str] = None, phase_frame: Optional[str] = None) -> None:
    """Raise ValueError ("trained for 8 UAVs / obs_dim 10, scenario has 16 UAVs / obs_dim 10") when a
    learned policy cannot act in a scenario of ``n_uavs`` UAVs with these observation sizes, or (given
    ``displacement_frame`` / ``phase_frame``) when its displacement or phase inputs were measured in another
    frame (same sizes, other meaning: a silent misreading otherwise)."""
    dims = policy_dims(policy)
    if dims is None:
        return
    trained_env = (getattr(policy, "meta", None) or {}).get("env") or {}
    for name, have_frame, default in (("displacement_frame", displacement_frame, "start"),
                                      ("phase_frame", phase_frame, "centre")):
        frame = trained_env.get(name, default)
        if have_frame is not None and frame != have_frame:
            raise ValueError(f"policy {getattr(policy, 'name', policy)!s} reads {name} {frame}, the scenario "
                             f"has {have_frame}: evaluate it with --set {name}={frame}")
    key = "obs_dim" if "obs_dim" in dims else "state_dim"
    have = {"n_uavs": int(n_uavs), "obs_dim": int(obs_dim), "state_dim": int(state_dim)}
    if dims["n_uavs"] != have["n_uavs"] or dims[key] != have[key]:
        hint = (" (a MAPPO policy without the agent-id feature runs on other swarm sizes: marl-vaa evaluate "
                "--retarget, or marl_vaa.algos.policies.retarget)" if key == "obs_dim" and dims[key] == have[key] else "")
        raise ValueError(f"policy {getattr(policy, 'name', policy)!s} was trained for {dims['n_uavs']} UAVs / {key} "
                         f"{dims[key]}, scenario has {have['n_uavs']} UAVs / {key} {have[key]}: run it on a scenario "
                         f"with its swarm size and observation (marl-vaa evaluate without --scenario and --set uses "
                         f"its training scenario){hint}")


class ParallelActor:
    """Acts with ``policy`` (a :class:`Policy` or a loaded learned one, e.g. ``load_policy("runs/.../policy.pt")``
    or ``make_policy("phase_rule")``) in this project's PettingZoo ``parallel_env``, as ``marl-vaa evaluate``
    acts: the local observations, the global state and the env's core go to ``policy.act``::

        env = marl_vaa.parallel_env(preset="paper-8", motion="hold")
        actor = ParallelActor(load_policy("runs/mappo-paper-8-s0/policy.pt"), env)
        obs, infos = env.reset(seed=0)
        actor.reset()                        # optional: the first step after env.reset() does it too
        while env.agents:
            obs, rewards, terms, truncs, infos = env.step(actor(obs))

    Each action is the agent's weight in [0, 1], a float32 array of shape (1,). The env must be in the
    continuous action mode (the mode every policy here is evaluated in), and a learned policy must fit it
    (:func:`check_policy_fits`: swarm size, observation, displacement and phase frames)."""

    def __init__(self, policy, env):
        from pettingzoo import AECEnv

        if isinstance(env, AECEnv):
            raise ValueError(f"ParallelActor needs this project's PettingZoo parallel env, got the AEC env "
                             f"{type(env).__name__}, which is stepped one agent at a time: use "
                             "marl_vaa.parallel_env(...) with the same settings")
        if not all(hasattr(env, k) for k in ("core", "config", "possible_agents", "state")):
            raise ValueError(f"ParallelActor needs this project's PettingZoo parallel env (marl_vaa.parallel_env(...), "
                             f"with its .core, .config, .possible_agents and .state()), got {type(env).__name__}")
        if getattr(env.config, "action_mode", "continuous") != "continuous":
            raise ValueError(f"ParallelActor needs an env in the continuous action mode (weights), got action_mode "
                             f"{env.config.action_mode!r}; allowed: continuous")
        cfg = env.config
        check_policy_fits(policy, cfg.n_uavs, env.core.obs_dim, env.core.state_dim, cfg.displacement_frame,
                          cfg.phase_frame)
        self.policy, self.env = policy, env
        self.reset()

    def reset(self) -> None:
        """Start a new episode: the policy's memory starts again (done by itself on the first step after
        ``env.reset()``)."""
        dev = self.env.core.device
        self.policy.reset(1, device=dev)
        self._starts = torch.ones(1, device=dev)

    @torch.no_grad()
    def __call__(self, observations: dict) -> dict:
        """{agent: local observation} of every live agent -> {agent: weight array (1,)}."""
        agents, core = self.env.possible_agents, self.env.core
        missing = [a for a in agents if a not in observations]
        if missing:
            raise ValueError(f"observations lack agent(s) {missing}; the episode is over (call env.reset()) or the "
                             "dict is not the env's")
        if int(core.steps[0]) == 0:  # the episode's first step (env.reset() was called): its memory starts again
            self.reset()
        obs = torch.as_tensor(np.stack([observations[a] for a in agents]), device=core.device).unsqueeze(0)
        state = torch.as_tensor(self.env.state(), device=core.device).unsqueeze(0)
        w = self.policy.act(obs, state, core, self._starts).reshape(-1).clamp(0, 1)
        self._starts = torch.zeros(1, device=core.device)
        w = w.detach().cpu().numpy().astype(np.float32)
        return {a: w[i : i + 1] for i, a in enumerate(agents)}
