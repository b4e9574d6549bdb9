"""``marl-vaa evaluate``: run a policy on held-out seeds and write per-episode and per-step metrics.

    marl-vaa evaluate RUN_DIR_OR_POLICY [--scenario PRESET_OR_YAML] [--set key=value] [--episodes K] [--out DIR]

RUN_DIR_OR_POLICY is a run directory (its ``policy.pt``), a policy file, a training checkpoint of a
recurrent run (``RUN_DIR/checkpoints/step-<env steps>.pt`` kept with ``checkpoint_keep_every``, or
``latest.pt``: the policy at that point of training), or a non-learning policy name (static, phase_rule,
oracle, gradient_oracle). With ``--checkpoints`` a run directory's kept checkpoints are evaluated in turn: a
held-out learning curve (:func:`evaluate_curve`). Every policy sees exactly the same swarms,
winds and noise for a given seed: all episodes run in parallel on the batched core, and the
core's random stream does not depend on the actions.

Metrics: D_dB (exact sphere directivity), M_dB on the training sampler, M_dB refined (dense
search + local refinement) and M_dB on held-out directions (a randomly rotated Fibonacci set)
at the steps listed in ``refined_steps``, the reward, the recovery fraction
(D - D_static) / (D_oracle - D_static) in dB, separation violations, the share of UAVs the policy switches
off (``off_fraction``: weight < 0.01; a policy at >= 0.9 is reported as nearly silent) and the per-decision latency.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np
import torch

from .config import EnvConfig, check_seed, load_env_config, preset_names
from .resources import find_config
from .physics import FibonacciSampler, RefinedSampler, max_sidelobe_level
from .artifacts import check_folder, run_folder, write_csv, write_json
from .algos.policies import check_policy_fits, policy_dims  # noqa: F401  (re-exported)
from .physics.beam import MIN_GAP_DB, SILENT_FRACTION, off_fraction, recovery_fraction  # noqa: F401  (the project's one definition)
from .yaml_input import parse_sets

EVAL_SEED = 1_000_003  # held-out: training seeds are small integers
HELDOUT_SAMPLER = FibonacciSampler(n_points=4096, seed=777)
def mean_ci(x: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of the 95% confidence interval (Student t) of the samples ``x``."""
    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return float("nan"), float("nan")
    if a.size == 1:
        return float(a[0]), float("nan")
    from statistics import NormalDist

    t = _t975(a.size - 1) if a.size < 31 else NormalDist().inv_cdf(0.975)
    return float(a.mean()), float(t * a.std(ddof=1) / math.sqrt(a.size))


def t975(dof: float) -> float:
    """The 97.5% quantile of Student's t with ``dof`` degrees of freedom (a non-integer dof, such as
    Welch's, rounds down: the wider interval); the normal quantile from 31 on."""
    from statistics import NormalDist

    d = int(math.floor(dof))
    if d < 1:
        raise ValueError(f"t975 needs dof >= 1, got {dof!r}")
    return _t975(d) if d < 31 else NormalDist().inv_cdf(0.975)


def _t975(dof: int) -> float:
    table = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
             2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
             2.045, 2.042]
    return table[dof - 1]


def resolve_policy(spec: str | object, deterministic: bool = True, **kw):
    """A Policy from a run directory, a policy file, a recurrent run's training checkpoint (its policy at that
    point: :func:`marl_vaa.train.checkpoint_policy`), a non-learning name, or a Policy object. ``deterministic``
    False: a learned policy samples its actions instead of acting at their mean (Beta mean / SB3 ``deterministic``)."""
    from .algos.policies import UnknownPolicyError, load_policy, make_policy

    if not isinstance(spec, (str, Path)):
        return spec
    p = Path(spec)
    if p.is_dir():
        if not (p / "policy.pt").exists():
            raise FileNotFoundError(f"{p} has no policy.pt (is the training finished?)")
        return load_policy(p / "policy.pt", deterministic=deterministic)
    if p.suffix == ".pt" or p.exists():
        try:
            return load_policy(p, deterministic=deterministic)
        except ValueError as not_policy:  # (a damaged or foreign file, or a training checkpoint)
            from .train import checkpoint_policy

            try:
                return checkpoint_policy(p, deterministic=deterministic)
            except (ValueError, FileNotFoundError):
                raise not_policy from None
    try:
        return make_policy(str(spec), **kw)
    except UnknownPolicyError as e:
        raise ValueError(f"{e}, or a recurrent run's training checkpoint (RUN_DIR/checkpoints/*.pt)") from None


@torch.no_grad()
def evaluate_policy(policy, env_config: EnvConfig, episodes: int = 20, seed: int = EVAL_SEED,
                    refined_steps: Optional[Sequence[int]] = None, refined_sampler=None,
                    refined_episodes: Optional[int] = None, keep_steps: bool = True,
                    reference: Optional[dict] = None, progress: bool = False) -> dict:
    """Run ``episodes`` full episodes in parallel; returns {"episodes": [...], "steps": [...], "summary": {...}}.

    ``refined_steps``: step indices at which M is also measured with the refined and the held-out
    samplers (default: the last step), on the first ``refined_episodes`` episodes (default all).
    The refined search costs ~1-3 s per swarm.
    ``reference``: the output of :func:`reference_trace` for the same config, episodes and seed. The
    oracle directivity (dB) per step is then taken from it instead of being solved again (it does not
    depend on the policy: the core's motion and random stream ignore the actions); the static
    directivity, computed anyway, is checked against it to catch a reference from other episodes.
    ``progress``: a progress bar over the episode steps (and the refined-M searches).
    A learned policy for another swarm size or observation raises ValueError before anything runs.
    """
    from .envs.vector import SwarmVectorEnv

    cfg = env_config.for_evaluation(info_oracle=reference is None)  # weights in [0, 1]: continuous action mode
    T = cfg.max_cycles
    refined_steps = sorted(set([T - 1] if refined_steps is None else refined_steps))
    refined_sampler = refined_sampler or RefinedSampler()
    venv = SwarmVectorEnv(cfg, num_envs=episodes, seed=seed)
    check_policy_fits(policy, cfg.n_uavs, venv.obs_dim, venv.state_dim, cfg.displacement_frame, cfg.phase_frame)
    obs, state, info = venv.reset(seed=seed)
    core = venv.core
    policy.reset(episodes, device=core.device)
    starts = torch.ones(episodes, device=core.device)
    from_info = ("D_dB", "M_dB", "oracle_D_dB", "static_D_dB", "separation_violations")
    keys = ("reward",) + from_info + ("off_fraction",)
    per = {k: torch.zeros(T, episodes) for k in keys}
    refined = {"M_refined_dB": [], "M_heldout_dB": []}
    act_time = 0.0
    from tqdm.auto import tqdm

    bar = tqdm(total=T, unit=" steps", desc=f"evaluate {getattr(policy, 'name', 'policy')}", disable=not progress,
               dynamic_ncols=True, leave=True)
    for t in range(T):
        t0 = time.perf_counter()
        w = policy.act(obs, state, core, starts)
        act_time += time.perf_counter() - t0
        w = w.to(core.dtype)
        if t in refined_steps and refined_episodes != 0:  # the beam the step is about to measure (decision instant)
            k = episodes if refined_episodes is None else min(int(refined_episodes), episodes)
            bar.set_postfix_str(f"refined M search on {k} swarm(s)")
            c, u0 = core.bs_direction(core.positions[:k])
            rel = (core.positions[:k] - c.unsqueeze(1)).double()
            a = torch.polar(w[:k].clamp(0, 1).double(), core.phases[:k].double())
            refined["M_refined_dB"].append(max_sidelobe_level(rel, a, u0.double(), cfg.wavelength,
                                                              sampler=refined_sampler, mainlobe=cfg.mainlobe))
            refined["M_heldout_dB"].append(max_sidelobe_level(rel, a, u0.double(), cfg.wavelength,
                                                              sampler=HELDOUT_SAMPLER, mainlobe=cfg.mainlobe))
        per["off_fraction"][t] = off_fraction(w.clamp(0, 1)).cpu()
        obs, state, reward, term, trunc, info = venv.step(w)
        per["reward"][t] = reward.float().cpu()
        for k in from_info:
            if k != "oracle_D_dB" or reference is None:
                per[k][t] = info[k].float().cpu()
        starts = (term | trunc).float()
        bar.update(1)
    bar.close()
    if reference is not None:
        _check_reference(reference, per["static_D_dB"], T, episodes)
        per["oracle_D_dB"] = torch.as_tensor(reference["oracle_D_dB"], dtype=torch.float32)
    n = cfg.n_uavs
    episodes_out = []
    for e in range(episodes):
        d, ds, do = per["D_dB"][:, e].mean().item(), per["static_D_dB"][:, e].mean().item(), per["oracle_D_dB"][:, e].mean().item()
        row = {"episode": e, "seed": seed, "return": per["reward"][:, e].sum().item(),
               "reward": per["reward"][:, e].mean().item(), "D_dB": d, "M_dB": per["M_dB"][:, e].mean().item(),
               "static_D_dB": ds, "oracle_D_dB": do,
               "recovery_fraction": recovery_fraction(d, ds, do),
               "separation_violations": per["separation_violations"][:, e].sum().item(),
               "off_fraction": per["off_fraction"][:, e].mean().item()}
        if refined["M_refined_dB"] and e < refined["M_refined_dB"][0].shape[0]:
            row["M_refined_dB"] = float(torch.stack([m[e] for m in refined["M_refined_dB"]]).mean())
            row["M_heldout_dB"] = float(torch.stack([m[e] for m in refined["M_heldout_dB"]]).mean())
            row["M_train_at_refined_steps_dB"] = float(per["M_dB"][refined_steps, e].mean())
        episodes_out.append(row)
    summary = {"policy": getattr(policy, "name", str(policy)), "decentralised": bool(getattr(policy, "decentralised", False)),
               "episodes": episodes, "seed": seed, "n_uavs": n, "wind": cfg.wind, "wind_speed": cfg.wind_speed,
               "motion": cfg.motion, "reward_kind": cfg.reward, "scenario": env_config.to_dict(),
               "sampler": core.sampler.describe(),
               "refined_sampler": refined_sampler.describe(), "heldout_sampler": HELDOUT_SAMPLER.describe(),
               "refined_steps": refined_steps,
               "refined_episodes": episodes if refined_episodes is None else min(int(refined_episodes), episodes),
               "latency_ms_per_step": 1e3 * act_time / T,
               "latency_ms_per_decision": 1e3 * act_time / T / episodes / (n if getattr(policy, "decentralised", False) else 1)}
    for k in episodes_out[0]:
        if k in ("episode", "seed"):
            continue
        m, ci = mean_ci([r[k] for r in episodes_out if k in r])
        summary[k] = m
        summary[k + "_ci95"] = ci
    # the cell's recovery fraction from the mean dB values (a mean of per-episode ratios blows up where
    # the oracle gains almost nothing); the CI stays the per-episode one
    summary["recovery_fraction"] = recovery_fraction(summary["D_dB"], summary["static_D_dB"], summary["oracle_D_dB"])
    out = {"summary": summary, "episodes": episodes_out}
    if keep_steps:
        out["steps"] = [{"episode": e, "step": t, **{k: float(per[k][t, e]) for k in keys}}
                        for e in range(episodes) for t in range(T)]
    return out


@torch.no_grad()
def reference_trace(env_config: EnvConfig, episodes: int = 20, seed: int = EVAL_SEED, progress: bool = False) -> dict:
    """Per-step oracle and static directivity (dB), lists shaped [steps][episodes], of the episodes that
    :func:`evaluate_policy` runs for this config and seed; pass it as ``reference=`` to evaluate many
    policies on one scenario without solving the oracle for each (the oracle is ~2/3 of a cell's cost).
    ``progress``: a progress bar over the steps."""
    from .envs.vector import SwarmVectorEnv

    cfg = env_config.for_evaluation(info_oracle=True)
    venv = SwarmVectorEnv(cfg, num_envs=episodes, seed=seed)
    venv.reset(seed=seed)
    w = torch.ones(episodes, cfg.n_uavs, dtype=venv.core.dtype, device=venv.core.device)
    oracle, static = [], []
    from tqdm.auto import tqdm

    for _ in tqdm(range(cfg.max_cycles), desc="oracle reference", unit=" steps", disable=not progress,
                  dynamic_ncols=True, leave=True):
        *_, info = venv.step(w)
        oracle.append(info["oracle_D_dB"].double().cpu().tolist())
        static.append(info["static_D_dB"].double().cpu().tolist())
    return {"episodes": episodes, "seed": seed, "oracle_D_dB": oracle, "static_D_dB": static}


def _check_reference(reference: dict, static_db: torch.Tensor, steps: int, episodes: int) -> None:
    ref = torch.as_tensor(reference.get("static_D_dB", []), dtype=torch.float64)
    if tuple(ref.shape) != (steps, episodes) or tuple(torch.as_tensor(reference.get("oracle_D_dB", [])).shape) != (steps, episodes):
        raise ValueError(f"reference has shape {tuple(ref.shape)}, expected ({steps}, {episodes}) = (steps, episodes); "
                         "build it with reference_trace for the same config, episodes and seed")
    err = float((ref - static_db.double()).abs().max())
    if err > 1e-3:
        raise ValueError(f"reference is from other episodes (static directivity differs by up to {err:.3g} dB); "
                         "build it with reference_trace for the same config, episodes and seed")


def write_results(result: dict, out_dir: Path) -> None:
    """JSON (summary + per-episode) and CSVs (per-episode, per-step), atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "summary.json", {"summary": result["summary"], "episodes": result["episodes"]})
    write_csv(out_dir / "episodes.csv", result["episodes"])
    if "steps" in result:
        write_csv(out_dir / "steps.csv", result["steps"])


def training_scenario(path: str | Path) -> Optional[EnvConfig]:
    """The env of a run directory (its config.yaml) or of a training config file (a YAML with ``algo`` and
    ``env``); None for any other path (an env YAML)."""
    from .train import TOP_KEYS, load_train_config
    from .yaml_input import read_yaml_mapping

    p = Path(path)
    p = p / "config.yaml" if p.is_dir() else p
    if not p.is_file():
        raise FileNotFoundError(f"--scenario {path}: a folder without config.yaml (allowed: a run directory, a preset, "
                                "an env YAML file or a training config)")
    data = read_yaml_mapping(p, what="scenario")
    if not ("algo" in data and "env" in data):
        return None
    return load_train_config(data={k: data[k] for k in TOP_KEYS if k in data}).env_config()


def scenario_text(cfg: EnvConfig) -> str:
    """A short description of an evaluation scenario: UAVs, wind, speed (m/s), motion, beam timing, reward."""
    wind = f"{cfg.wind} wind at {cfg.wind_speed:g} m/s"
    if cfg.wind == "random":  # type and speed drawn per episode
        lo, hi = (cfg.wind_params or {}).get("speed_range", (None, None))
        types = "/".join((cfg.wind_params or {}).get("types", [])) or "random"
        wind = f"random wind ({types}" + (f", {lo:g}-{hi:g} m/s" if lo is not None else "") + ")"
    return f"{cfg.n_uavs} UAVs, {wind}, motion {cfg.motion}, beam timing {cfg.beam_timing}, reward {cfg.reward}"


def policy_source(spec: str) -> str:
    """What ``marl-vaa evaluate`` was given as the policy: the absolute path of a run directory or policy file
    (a run's own RUN_DIR/policy.pt counts as its run directory), else the name of a hand-made policy."""
    p = Path(spec)
    if not p.exists():
        return str(spec)
    return str((run_folder(p) or p).resolve())


def other_evaluation(out: Path, policy: str, cfg: EnvConfig, episodes: int, seed: int,
                     source: Optional[str] = None) -> Optional[str]:
    """What the evaluation already in ``out`` (its summary.json) was of, when it is not this one (another policy
    name or ``source``, scenario, episode count or seed); None when ``out`` holds none or the same one. A summary
    written before the scenario was stored is compared on its swarm size, wind, speed, motion and reward; a
    scenario field added to EnvConfig since it was written counts at its default."""
    path = Path(out) / "summary.json"
    if not path.is_file():
        others = [n for n in ("episodes.csv", "steps.csv") if (Path(out) / n).exists()]
        return f"unknown origin (it has {', '.join(others)}, which this would replace, and no summary.json)" if others else None
    try:
        old = json.loads(path.read_text())["summary"]
    except (ValueError, KeyError, TypeError):
        return "unknown origin (its summary.json cannot be read)"
    want = json.loads(json.dumps(cfg.to_dict()))
    if isinstance(old.get("scenario"), dict):
        default = json.loads(json.dumps(EnvConfig().to_dict()))
        same_scenario = {**default, **old["scenario"]} == want
    else:
        same_scenario = (old.get("n_uavs"), old.get("wind"), old.get("wind_speed"), old.get("motion"),
                         old.get("reward_kind")) == (cfg.n_uavs, cfg.wind, cfg.wind_speed, cfg.motion, cfg.reward)
    same = (old.get("policy") == policy and old.get("episodes") == episodes and old.get("seed") == seed
            and same_scenario and old.get("policy_source", source) == source)
    if same:
        return None
    if "scenario" in old:
        try:
            desc = scenario_text(EnvConfig.from_dict(old["scenario"]))
        except (ValueError, TypeError):
            desc = "another scenario"
    else:
        desc = f"{old.get('n_uavs', '?')} UAVs, {old.get('wind', '?')} wind at {old.get('wind_speed', '?')} m/s"
    src = f" ({old['policy_source']})" if old.get("policy_source") not in (None, source) else ""
    return (f"{old.get('policy', '?')}{src} on {desc}, {old.get('episodes', '?')} episodes "
            f"(seed {old.get('seed', '?')})")


HELP_EPILOG = """\
examples:
  marl-vaa evaluate runs/mappo-paper-8-s0
  marl-vaa evaluate runs/mappo-paper-8-s0 --scenario realistic-8 --set env.wind=dryden
  marl-vaa evaluate runs/mappo-paper-8-s0 --set wind_speed=12 --episodes 50 --out runs/mappo-paper-8-s0/eval-wind12
  marl-vaa evaluate runs/mappo-paper-8-s0/checkpoints/step-000200000.pt   (a kept checkpoint: writes RUN_DIR/eval-step-000200000)
  marl-vaa evaluate runs/mappo-paper-8-s0 --checkpoints   (a held-out learning curve over its kept checkpoints)
  marl-vaa evaluate phase_rule --scenario paper-16

Every policy sees the same swarms, winds and noise for a given --seed and --episodes: the episodes are
one batch drawn from --seed, so another --episodes count is another set of episodes (episode k is not
the same one). Writes summary.json,
episodes.csv and steps.csv (a run directory's own evaluation goes to RUN_DIR/eval: give each other
scenario its own --out, e.g. --out RUN_DIR/eval-wind12; an evaluation of another scenario, episode
count or seed already there is refused unless --overwrite). D is the exact directivity toward the base station (dB, higher is
better); M is the maximum sidelobe level relative to the beam (dB, lower is better; M > 0 dB means a
sidelobe stronger than the beam toward the base station)."""


def scenario_sets(sets) -> dict:
    """``--set`` items of ``marl-vaa evaluate`` -> scenario overrides: keys of the env (``wind_speed=12``), also
    written as in a training config (``env.wind_speed=12``); ``preset`` is pointed at ``--scenario``."""
    overrides = parse_sets(sets)
    env = overrides.pop("env", None)
    if env is not None:
        if not isinstance(env, dict):
            raise ValueError("--set env=...: give the scenario's keys one at a time, e.g. --set wind_speed=12 "
                             "(or env.wind_speed=12)")
        both = sorted(set(env) & set(overrides))
        if both:
            raise ValueError(f"--set gives {both[0]} both as {both[0]} and as env.{both[0]}; allowed: one of them")
        overrides = {**env, **overrides}
    other = [k for k in ("train", "eval", "algo", "seed", "run_dir") if k in overrides]
    if other:
        raise ValueError(f"--set {other[0]}...: a training setting, not the scenario's; marl-vaa evaluate takes the "
                         "scenario's keys (e.g. --set wind_speed=12) and --seed for the held-out episodes")
    if "preset" in overrides:
        raise ValueError(f"--set preset={overrides['preset']}: the scenario's preset is --scenario, e.g. "
                         f"--scenario {overrides['preset']}")
    return overrides


def check_fits(policy, env_config: EnvConfig) -> None:
    """ValueError (one line) when the learned ``policy`` cannot act in ``env_config`` (swarm size, observation
    sizes, displacement and phase frames: :func:`check_policy_fits` on one swarm of the evaluation scenario)."""
    from .envs.vector import SwarmVectorEnv

    cfg = env_config.for_evaluation(info_oracle=False)
    venv = SwarmVectorEnv(cfg, num_envs=1, seed=0)
    check_policy_fits(policy, cfg.n_uavs, venv.obs_dim, venv.state_dim, cfg.displacement_frame, cfg.phase_frame)


def default_out(policy: str) -> Path:
    """Where ``marl-vaa evaluate POLICY`` writes without ``--out``: RUN_DIR/eval for a run directory or a
    run's own policy file (RUN_DIR/policy.pt), RUN_DIR/eval-<stem> for one of its training checkpoints
    (RUN_DIR/checkpoints/step-000200000.pt -> RUN_DIR/eval-step-000200000), else out/eval/<name> (the file's
    stem or the policy's name)."""
    p = Path(policy)
    if p.is_dir():
        return p / "eval"
    if p.is_file() and p.parent.name == "checkpoints" and (p.parent.parent / "config.yaml").is_file():
        return p.parent.parent / f"eval-{p.stem}"
    run = run_folder(p)
    return run / "eval" if run is not None else Path("out/eval") / p.stem


# ---------------------------------------------------------------------- held-out learning curve
# ``marl-vaa evaluate RUN_DIR --checkpoints`` runs each ``RUN_DIR/checkpoints/step-<env steps>.pt`` (kept with
# ``checkpoint_keep_every``) and the run's final ``policy.pt`` on one set of held-out episodes (one oracle reference
# solved for all of them), writes each evaluation to ``OUT/<checkpoint>/`` as ``marl-vaa evaluate`` would, and the
# curve (one row per checkpoint: env steps, D, M, reward, recovery, each with its 95% CI) to ``OUT/curve.csv`` and
# ``OUT/curve.json``. An evaluation already in its folder with the same scenario, episodes and seed is read back, not
# run again, so an interrupted curve resumes where it stopped. progress.csv holds the curve on the training wind,
# sampled by the trainer; this one is on held-out episodes.
CURVE_KEYS = ("D_dB", "M_dB", "reward", "recovery_fraction", "off_fraction")


def curve_points(run_dir: str | Path) -> list[Path]:
    """The files of a run's held-out curve, oldest first: its kept checkpoints, then its policy.pt when there is
    one (skipped by :func:`evaluate_curve` when it is at the last kept checkpoint's env steps). ValueError (one
    line) for a folder that is not a run or a run that keeps no checkpoints."""
    from .train import kept_checkpoints

    run = Path(run_dir)
    if not (run / "config.yaml").is_file():
        raise ValueError(f"--checkpoints {run}: not a run directory (no config.yaml); allowed: the folder of a "
                         "recurrent run trained with checkpoint_keep_every")
    kept = kept_checkpoints(run)
    if not kept:
        raise ValueError(f"--checkpoints {run}: the run keeps no checkpoints (checkpoints/step-*.pt); train it with "
                         "--set checkpoint_keep_every=ENV_STEPS, or evaluate its policy.pt without --checkpoints")
    return kept + ([run / "policy.pt"] if (run / "policy.pt").is_file() else [])


def point_name(path: Path) -> str:
    """The folder of one point's evaluation: the checkpoint's stem (step-000200000), or ``final`` for policy.pt."""
    return "final" if path.name == "policy.pt" else path.stem


def _refined_count(summary_path: Path) -> Optional[int]:
    """The refined-M episode count of the evaluation in ``summary_path`` (None when there is none)."""
    try:
        return int(json.loads(summary_path.read_text())["summary"]["refined_episodes"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def evaluate_curve(run_dir: str | Path, env_config: EnvConfig, out: str | Path, episodes: int = 20,
                   seed: int = EVAL_SEED, overwrite: bool = False, progress: bool = False,
                   load: Optional[Callable] = None, log=print, refined_episodes: Optional[int] = None) -> list[dict]:
    """Evaluate every point of :func:`curve_points` on ``env_config`` (``episodes`` held-out episodes from
    ``seed``); returns the curve's rows (``env_steps``, ``point``, ``finished`` and :data:`CURVE_KEYS` with
    ``_ci95``) and writes them to ``out``/curve.csv and curve.json. ``load``: path -> policy (default
    :func:`marl_vaa.evaluate.resolve_policy`). A folder of ``out`` holding an evaluation of something else is refused
    before anything runs, unless ``overwrite``. ``refined_episodes``: as in :func:`evaluate_policy` (0: no refined
    or held-out M, the costly part of a point); a point evaluated with another count, or before its checkpoint
    file was written (a run trained again in its folder), is evaluated again."""
    load = load or resolve_policy
    out = Path(out)
    points = curve_points(run_dir)
    policies, todo = [], []
    for path in points:
        pol = load(str(path))
        steps = (getattr(pol, "meta", {}) or {}).get("env_steps")
        if policies and path.name == "policy.pt" and steps == (policies[-1][1].meta or {}).get("env_steps"):
            break  # the final policy is the last kept checkpoint's
        check_fits(pol, env_config)
        name, source = getattr(pol, "name", str(pol)), str(path.resolve())
        other = other_evaluation(out / point_name(path), name, env_config, episodes, seed, source)
        if other and not overwrite:
            raise ValueError(f"{out / point_name(path)} already holds an evaluation of {other}; write the curve "
                             "elsewhere with --out DIR, or replace it with --overwrite")
        summary = out / point_name(path) / "summary.json"
        done = (not other and _refined_count(summary) == (episodes if refined_episodes is None else
                                                          min(int(refined_episodes), episodes))
                and summary.stat().st_mtime >= path.stat().st_mtime)  # (not of an earlier run in this folder)
        policies.append((path, pol, source))
        todo.append(not done)
    reference = reference_trace(env_config, episodes=episodes, seed=seed, progress=progress) if any(todo) else None
    rows = []
    for (path, pol, source), run_it in zip(policies, todo):
        folder = out / point_name(path)
        if run_it:
            res = evaluate_policy(pol, env_config, episodes=episodes, seed=seed, reference=reference, progress=progress,
                                  refined_episodes=refined_episodes)
            res["summary"]["policy_source"] = source
            write_results(res, folder)
            summary = res["summary"]
        else:
            summary = json.loads((folder / "summary.json").read_text())["summary"]
        meta = getattr(pol, "meta", {}) or {}
        row = {"env_steps": meta.get("env_steps"), "point": point_name(path), "finished": bool(meta.get("finished"))}
        for k in CURVE_KEYS:
            row[k], row[f"{k}_ci95"] = summary.get(k), summary.get(f"{k}_ci95")
        rows.append(row)
        log(f"{row['point']} ({row['env_steps']:,} env steps){'' if run_it else ' (read back)'}: D {row['D_dB']:.2f} "
            f"+- {row['D_dB_ci95']:.2f} dB, M {row['M_dB']:.2f} dB, reward {row['reward']:.3f}")
    write_csv(out / "curve.csv", rows)
    write_json(out / "curve.json", {"run": str(Path(run_dir).resolve()), "episodes": episodes, "seed": seed,
                                    "scenario": env_config.to_dict(), "curve": rows})
    return rows


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="marl-vaa evaluate", formatter_class=argparse.RawDescriptionHelpFormatter,
                                description="Run a policy on held-out episodes and write per-episode and "
                                            "per-step metrics (JSON + CSV).", epilog=HELP_EPILOG)
    from .algos.policies import POLICY_NAMES

    p.add_argument("policy", help="a run directory (its policy.pt), a policy file, a training checkpoint of a recurrent "
                                  f"run (RUN_DIR/checkpoints/*.pt), or one of {', '.join(POLICY_NAMES)}")
    p.add_argument("--scenario", default=None, metavar="PRESET_OR_YAML",
                   help=f"preset name ({', '.join(preset_names())}), env YAML, or a run directory / training config "
                        "(its env: e.g. a hand-made policy on a run's training scenario) (default: the policy's training "
                        "scenario; paper-8 for the non-learning policies)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value (YAML value), repeatable, e.g. --set wind_speed=12 (default: none)")
    p.add_argument("--episodes", type=int, default=20, help="held-out episodes, run in parallel (default: 20)")
    p.add_argument("--seed", type=int, default=EVAL_SEED, help=f"seed of the held-out episodes (default: {EVAL_SEED})")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default: RUN_DIR/eval for a run directory or its policy.pt, "
                        "RUN_DIR/eval-<checkpoint> for one of its checkpoints, else out/eval/<policy>)")
    p.add_argument("--retarget", action="store_true",
                   help="run a MAPPO policy (one shared per-UAV actor) on the scenario's swarm size, e.g. a paper-8 "
                        "run with --set n_uavs=16 (its training scenario at 16 UAVs; --scenario paper-16 is the bare "
                        "preset: constant wind, drift) (default: the policy's own size only)")
    p.add_argument("--refined-episodes", type=int, default=None, metavar="K",
                   help="measure M also with the refined and held-out searches on the first K episodes, at the last "
                        "step (1-3 s per swarm; 0: none) (default: every episode)")
    p.add_argument("--checkpoints", action="store_true",
                   help="a held-out learning curve: evaluate every kept checkpoint of the run directory "
                        "(checkpoints/step-*.pt, kept with checkpoint_keep_every) and its policy.pt on the same "
                        "episodes; writes OUT/<checkpoint>/ and OUT/curve.csv (default OUT: RUN_DIR/eval-checkpoints; "
                        "evaluations already there are read back) (default: the policy alone)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an evaluation in --out of another scenario, episode count or seed (default: refuse; "
                        "the same evaluation again is rewritten with the same numbers)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: a progress bar)")
    from .train import DEFAULT_TORCH_THREADS

    p.add_argument("--threads", type=int, default=DEFAULT_TORCH_THREADS,
                   help=f"torch threads (default: {DEFAULT_TORCH_THREADS}; more threads do not speed up these tensor "
                        "sizes on a shared 2-core machine and slow them down when it is busy)")
    a = p.parse_args(argv)
    if a.episodes < 1:
        raise SystemExit("marl-vaa evaluate: --episodes must be >= 1")
    if a.threads < 1:
        raise SystemExit(f"marl-vaa evaluate: --threads must be >= 1, got {a.threads}")
    if a.refined_episodes is not None and a.refined_episodes < 0:
        raise SystemExit(f"marl-vaa evaluate: --refined-episodes must be >= 0, got {a.refined_episodes}")
    torch.set_num_threads(a.threads)
    try:
        check_seed(a.seed, "--seed", none_ok=False)
    except ValueError as e:
        raise SystemExit(f"marl-vaa evaluate: {e}") from None
    out = a.out if a.out is not None else (Path(a.policy) / "eval-checkpoints" if a.checkpoints else default_out(a.policy))
    try:
        out = check_folder(out, "--out")
        if a.checkpoints:
            if a.retarget:
                raise ValueError("--checkpoints with --retarget: allowed: one of them")
            policy = resolve_policy(str(curve_points(a.policy)[-1]))  # (for the scenario it was trained on)
        else:
            policy = resolve_policy(a.policy)
        overrides = scenario_sets(a.set)
        if a.scenario is None:
            meta_env = getattr(policy, "meta", {}).get("env") if hasattr(policy, "meta") else None
            cfg = (EnvConfig.from_dict(meta_env) if meta_env else load_env_config("paper-8")).replace("--set", **overrides)
        elif Path(a.scenario).exists() or a.scenario.endswith((".yaml", ".yml")) or "/" in a.scenario:
            try:
                path = a.scenario if Path(a.scenario).exists() else find_config(a.scenario, "training")  # (or the bundled file)
            except FileNotFoundError:
                raise FileNotFoundError(f"--scenario {a.scenario}: no such file (allowed: a preset, "
                                        f"{', '.join(preset_names())}, an existing env YAML file, a training config "
                                        "or a run directory)") from None
            cfg = training_scenario(path)
            cfg = (cfg if cfg is not None else load_env_config(path=path)).replace("--set", **overrides)
        else:
            cfg = load_env_config(a.scenario).replace("--set", **overrides)
        if a.retarget and policy_dims(policy) is not None:  # (hand-made policies act for any swarm size)
            from .algos.policies import retarget

            policy = retarget(policy, cfg.n_uavs)
        if policy_dims(policy) is not None:  # a policy that cannot act here is named before the output folder
            check_fits(policy, cfg)
        if a.checkpoints:
            evaluate_curve(a.policy, cfg, out, episodes=a.episodes, seed=a.seed, overwrite=a.overwrite,
                           progress=not a.no_progress, refined_episodes=a.refined_episodes)
            print(f"held-out curve of {a.policy} on {scenario_text(cfg)}: wrote {out / 'curve.csv'}")
            return
        source = policy_source(a.policy)
        other = other_evaluation(out, getattr(policy, "name", str(policy)), cfg, a.episodes, a.seed, source)
        if other and not a.overwrite:
            raise ValueError(f"--out {out} already holds an evaluation of {other}; write this one elsewhere with "
                             "--out DIR, or replace it with --overwrite")
        res = evaluate_policy(policy, cfg, episodes=a.episodes, seed=a.seed, progress=not a.no_progress,
                              refined_episodes=a.refined_episodes)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"marl-vaa evaluate: {e}")
    except KeyboardInterrupt:
        if a.checkpoints:
            raise SystemExit(f"marl-vaa evaluate: interrupted; the checkpoints evaluated so far are in {out} and are "
                             "read back when the same command runs again") from None
        raise SystemExit("marl-vaa evaluate: interrupted; nothing was written") from None
    res["summary"]["policy_source"] = source
    write_results(res, out)
    s = res["summary"]
    ci = f" +- {s['D_dB_ci95']:.2f}" if s["episodes"] > 1 else ""  # (no interval from one episode)
    refined = f" (refined {s['M_refined_dB']:.2f})" if s.get("refined_episodes") else ""
    print(f"{s['policy']} on {scenario_text(cfg)}, {s['episodes']} episode{'s' if s['episodes'] > 1 else ''} "
          f"(seed {s['seed']}): D {s['D_dB']:.2f}{ci} dB, M {s['M_dB']:.2f} dB{refined}, reward {s['reward']:.3f}, "
          f"recovery {s['recovery_fraction']:.2f}; wrote {out}")
    if s["off_fraction"] >= SILENT_FRACTION:
        print(f"warning: {s['policy']} switches off {s['off_fraction']:.0%} of the UAVs on average (weight < 0.01): "
              "the swarm is nearly silent (docs/training.md, 'A silent policy')")


if __name__ == "__main__":
    main()
