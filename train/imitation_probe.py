"""Can MAPPO's actor represent a hand-made rule from its own inputs? Behaviour cloning as a probe.

    python train/imitation_probe.py --preset realistic-8 --rules phase_rule,kalman_rule
    python train/imitation_probe.py --preset realistic-8 --shared phasor --rules consensus_rule,kalman_consensus_rule

For each rule: roll it out on training episodes (seed 0, ``--envs`` swarms x ``--data-episodes`` episodes of the
training scenario of configs/mappo-<preset>.yaml), record every UAV's local observation row (what the MAPPO actor
reads) and the rule's weight, fit a fresh MAPPO actor of that config (encoder, LSTM, Beta head; hidden from the
config) by least squares of its Beta mean on the rule's weight over whole episodes (Adam, ``--iters`` minibatches
of ``--batch`` UAV-episodes), then evaluate the fitted actor (Beta mean, as every learned policy is evaluated) and
the rule itself on the held-out episodes of the ablation tables (seed 1000003, ``--episodes``).

What it tells: if the clone reaches the rule's D, the actor and its inputs can represent the rule, so a
reinforcement learner that stays below the rule is held back by learning, not by what it sees or can compute; a
clone below the rule bounds what this actor can take from the rule. The weights do not change where the UAVs fly,
so the only feedback of the actions on the inputs is the own previous weight in the row (the clone is trained on
the rule's and evaluated on its own). A memoryless rule (phase_rule: max(0, cos delta_hat), a function of two
inputs) is the control: its clone must reach it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.algos.networks import (ActorCritic, beta_params, check_action_margin, check_window,  # noqa: E402
                                     margin_weights, per_uav_dim)
from marl_vaa.algos.policies import make_policy  # noqa: E402
from marl_vaa.algos.ppo import RecurrentPolicy  # noqa: E402
from marl_vaa.config import preset_names  # noqa: E402
from marl_vaa.envs.vector import SwarmVectorEnv  # noqa: E402
from marl_vaa.evaluate import EVAL_SEED, evaluate_policy  # noqa: E402
from marl_vaa.runio import atomic_write_text, write_json  # noqa: E402
from marl_vaa.train import load_train_config, read_config_dir  # noqa: E402

DATA_SEED = 0  #: seed of the training episodes (the held-out episodes use EVAL_SEED)


def rule_data(rule: str, env_cfg, envs: int, episodes: int, seed: int = DATA_SEED):
    """Roll ``rule`` out for ``episodes`` episodes of ``envs`` swarms: (obs [T, M, D] float32, starts [T, M],
    weights [T, M]) with M = episodes x envs x N rows (one per UAV and episode), T = the episode length."""
    env = SwarmVectorEnv(env_cfg, num_envs=envs, seed=seed)
    obs, state, _ = env.reset(seed=seed)
    policy = make_policy(rule)
    policy.reset(envs, device=env.device)
    T, B, N = env_cfg.max_cycles, envs, env_cfg.n_uavs
    xs, ws = [], []
    starts = torch.ones(B, device=env.device)
    for _ in range(episodes):
        ep_x, ep_w = [], []
        for _ in range(T):
            w = policy.act(obs, state, env.core, starts)
            ep_x.append(obs.float().reshape(B * N, -1))
            ep_w.append(w.float().reshape(B * N))
            obs, state, _, term, trunc, _ = env.step(w)
            starts = (term | trunc).float()
        if not bool(starts.all()):
            raise RuntimeError("the swarms' episodes did not end together (a SwarmVectorEnv steps them in lockstep)")
        xs.append(torch.stack(ep_x))
        ws.append(torch.stack(ep_w))
    x, w = torch.cat(xs, 1), torch.cat(ws, 1)  # [T, M, D], [T, M]
    s = torch.zeros(T, x.shape[1])
    s[0] = 1.0
    return x, s, w


def clone(net: ActorCritic, x: torch.Tensor, starts: torch.Tensor, w: torch.Tensor, iters: int, batch: int,
          lr: float, seed: int = 0, log=print, at_mark=None) -> list[float]:
    """Fit the actor's Beta mean to ``w`` by least squares (Adam, minibatches of ``batch`` rows, whole episodes
    from a zero state). Returns the mean squared error (linear weight units) every tenth of the iterations;
    ``at_mark(iteration)``, if given, is called at each of those marks (e.g. to evaluate the actor so far)."""
    g = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(net.actor.parameters(), lr=lr)
    M, curve, acc = x.shape[1], [], []
    for it in range(iters):
        idx = torch.randint(0, M, (batch,), generator=g)
        out, _ = net.actor(x[:, idx], net.actor.initial_state(batch, x.device), starts[:, idx])
        a, b = beta_params(out)
        loss = (margin_weights((a / (a + b))[..., 0], net.action_margin) - w[:, idx]).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.actor.parameters(), 1.0)
        opt.step()
        acc.append(float(loss.detach()))
        if (it + 1) % max(1, iters // 10) == 0:
            curve.append(sum(acc) / len(acc))
            log(f"  iter {it + 1}: mse {curve[-1]:.5f}")
            acc = []
            if at_mark is not None:
                at_mark(it + 1)
    return curve


def probe_config(preset: str, shared: str | None = None, sets: tuple = ()):
    """The training config the probe rolls out and scores in: ``configs/mappo-<preset>.yaml`` with ``sets``
    (``KEY=VALUE``, as ``marl-vaa train --set``) and, if given, ``env.shared``; ValueError on a bad override."""
    return load_train_config(read_config_dir() / f"mappo-{preset}.yaml",
                             sets=list(sets) + ([f"env.shared={shared}"] if shared else []))


def probe(preset: str, rules: list[str], shared: str | None, envs: int, data_episodes: int, iters: int,
          batch: int, lr: float, episodes: int, hidden: int | None = None, eval_curve: bool = False,
          obs_norm: bool = False, window: int = 0, action_margin: float = 0.0, sets: tuple = (), log=print) -> dict:
    """Clone each rule into a fresh MAPPO actor and evaluate clone and rule on the same held-out episodes
    (``eval_curve``: the clone also at every tenth of the fit; ``hidden``: the actor's width, default the
    config's; ``obs_norm``: the actor standardises its inputs by the per-feature mean and std of the
    rule's training data, fixed before the fit, as ``train.obs_norm`` does with running statistics;
    ``window``: the actor's memory is its last ``window`` inputs through an MLP, as ``train.window``;
    ``action_margin``: the weight is the clipped, stretched Beta mean, as ``train.action_margin``; ``sets``:
    ``KEY=VALUE`` overrides of the config, as ``marl-vaa train --set``, e.g. ``env.motion=drift``)."""
    tc = probe_config(preset, shared, sets)
    env_cfg, hidden = tc.env_config(), hidden or tc.ppo_config().hidden
    probe_env = SwarmVectorEnv(env_cfg, num_envs=1, seed=0)
    out = {"preset": preset, "shared": env_cfg.shared, "hidden": hidden, "envs": envs, "data_episodes": data_episodes,
           "iters": iters, "batch": batch, "lr": lr, "episodes": episodes, "eval_seed": EVAL_SEED,
           "obs_norm": obs_norm, "window": window, "action_margin": action_margin, "sets": list(sets), "rules": {}}
    for rule in rules:
        t0 = time.perf_counter()
        x, s, w = rule_data(rule, env_cfg, envs, data_episodes)
        log(f"[{rule}] {x.shape[1]} UAV-episodes of {x.shape[0]} steps ({time.perf_counter() - t0:.0f} s)")
        torch.manual_seed(0)
        net = ActorCritic("mappo", env_cfg.n_uavs, probe_env.obs_dim, probe_env.state_dim, hidden,
                          per_uav_dim=per_uav_dim(probe_env.core.feature_names()), obs_norm=obs_norm,
                          window=window, action_margin=action_margin)
        if obs_norm:
            net.actor.norm.update(x)
        d_curve = []

        def at_mark(it):
            d = evaluate_policy(RecurrentPolicy(net, env_config=env_cfg), env_cfg, episodes=episodes,
                                refined_episodes=0, keep_steps=False)["summary"]["D_dB"]
            net.train()  # RecurrentPolicy sets eval mode (the actor has no dropout or batch norm: no effect)
            d_curve.append([it, d])
            log(f"  iter {it}: held-out D {d:.2f} dB")

        t0 = time.perf_counter()
        curve = clone(net, x, s, w, iters, batch, lr, log=log, at_mark=at_mark if eval_curve else None)
        fit_s = time.perf_counter() - t0
        ev_rule = evaluate_policy(make_policy(rule), env_cfg, episodes=episodes, refined_episodes=0, keep_steps=False)
        ev_clone = evaluate_policy(RecurrentPolicy(net, env_config=env_cfg), env_cfg, episodes=episodes,
                                   refined_episodes=0, keep_steps=False)
        row = {"rule": {k: ev_rule["summary"][k] for k in ("D_dB", "M_dB", "reward")},
               "clone": {k: ev_clone["summary"][k] for k in ("D_dB", "M_dB", "reward")},
               "mse_curve": curve, "weight_var": float(w.var()), "fit_s": round(fit_s, 1), "D_curve": d_curve}
        out["rules"][rule] = row
        log(f"[{rule}] rule D {row['rule']['D_dB']:.2f} dB, clone D {row['clone']['D_dB']:.2f} dB "
            f"(mse {curve[-1]:.5f} of variance {row['weight_var']:.4f}; fit {fit_s:.0f} s)")
    return out


def markdown(res: dict, command: str) -> str:
    """The probe's table."""
    memory = f"a window of its last {res['window']} inputs" if res.get("window") else "its LSTM"
    lines = [f"`{command}`: preset {res['preset']}, `shared: {res['shared']}`, MAPPO actor of hidden {res['hidden']}"
             f" (memory: {memory}){' with standardised inputs' if res.get('obs_norm') else ''}"
             f"{', action margin ' + str(res['action_margin']) if res.get('action_margin') else ''}, "
             f"trained on {res['envs'] * res['data_episodes']} episodes of the rule (seed {DATA_SEED}) for "
             f"{res['iters']} minibatches of {res['batch']} UAV-episodes; evaluated on {res['episodes']} held-out "
             f"episodes (seed {res['eval_seed']}).", "",
             "| rule | rule D (dB) | clone D (dB) | rule M (dB) | clone M (dB) | final mse / weight variance |",
             "|---|---|---|---|---|---|"]
    for name, r in res["rules"].items():
        lines.append(f"| {name} | {r['rule']['D_dB']:.2f} | {r['clone']['D_dB']:.2f} | {r['rule']['M_dB']:.2f} | "
                     f"{r['clone']['M_dB']:.2f} | {r['mse_curve'][-1] / max(r['weight_var'], 1e-12):.3f} |")
    for name, r in res["rules"].items():
        if r.get("D_curve"):
            marks = ", ".join(f"{it}: {d:.2f}" for it, d in r["D_curve"])
            mse = ", ".join(f"{m / max(r['weight_var'], 1e-12):.3f}" for m in r["mse_curve"])
            lines += ["", f"{name}, clone's held-out D (dB) during the fit (minibatches: D): {marks}; "
                      f"mse / weight variance at the same marks: {mse}."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    doc = __doc__.split("\n\n")
    p = argparse.ArgumentParser(prog="train/imitation_probe.py", description=doc[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog="\n\n".join(doc[1:]))
    p.add_argument("--preset", default="realistic-8", choices=preset_names(), help="(default: realistic-8)")
    p.add_argument("--shared", default=None, choices=("centroid", "phasor"),
                   help="the swarm's sharing (default: the preset's)")
    p.add_argument("--rules", default="phase_rule,kalman_rule", help="comma-separated decentralised rules to clone "
                   "(default: phase_rule,kalman_rule)")
    p.add_argument("--envs", type=int, default=64, help="swarms per data episode (default: 64)")
    p.add_argument("--data-episodes", type=int, default=4, help="training episodes per swarm (default: 4)")
    p.add_argument("--iters", type=int, default=3000, help="Adam minibatches (default: 3000)")
    p.add_argument("--batch", type=int, default=256, help="UAV-episodes per minibatch (default: 256)")
    p.add_argument("--hidden", type=int, default=None, help="the actor's width (default: the config's)")
    p.add_argument("--eval-curve", action="store_true",
                   help="also evaluate the clone at every tenth of the fit (default: at the end only)")
    p.add_argument("--obs-norm", action="store_true",
                   help="standardise the actor's inputs by the training data's per-feature mean and std (default: off)")
    p.add_argument("--window", type=int, default=0,
                   help="the actor's memory: its last K inputs through an MLP instead of the LSTM (default: 0, the LSTM)")
    p.add_argument("--action-margin", type=float, default=0.0,
                   help="weight = clip((1 + 2m) Beta mean - m, 0, 1), as train.action_margin (default: 0)")
    p.add_argument("--lr", type=float, default=3e-3, help="Adam step size (default: 0.003)")
    p.add_argument("--episodes", type=int, default=16, help="held-out evaluation episodes (default: 16)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default: 1)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, dotted keys, YAML values, repeatable, e.g. --set env.motion=drift")
    p.add_argument("--json", default=None, metavar="FILE", help="write the results as JSON (default: none)")
    p.add_argument("--markdown", default=None, metavar="FILE", help="write the table as Markdown (default: none)")
    a = p.parse_args(argv)
    for k in ("envs", "data_episodes", "iters", "batch", "episodes", "threads", "hidden"):
        if getattr(a, k) is not None and getattr(a, k) < 1:
            p.error(f"--{k.replace('_', '-')} must be >= 1, got {getattr(a, k)}")
    for check, value in ((check_window, a.window), (check_action_margin, a.action_margin)):
        try:  # the learners' own checks, their messages as the flags' errors
            check(value)
        except ValueError as e:
            p.error("--" + str(e).replace("action_margin", "action-margin", 1))
    if not (math.isfinite(a.lr) and a.lr > 0):
        p.error(f"--lr must be a finite number > 0, got {a.lr}")
    rules = [r for r in a.rules.split(",") if r]
    from marl_vaa.algos.rules import RULE_POLICIES

    allowed = ("phase_rule",) + tuple(RULE_POLICIES)
    bad = [r for r in rules if r not in allowed]
    if bad or not rules:
        p.error(f"--rules: unknown or empty {bad or a.rules!r}; allowed: {', '.join(allowed)}")
    try:  # a bad --set is one line before any rollout
        probe_config(a.preset, a.shared, a.set).env_config()
    except (ValueError, FileNotFoundError) as e:
        p.error(f"--set: {e}")
    torch.set_num_threads(a.threads)
    res = probe(a.preset, rules, a.shared, a.envs, a.data_episodes, a.iters, a.batch, a.lr, a.episodes,
                hidden=a.hidden, eval_curve=a.eval_curve, obs_norm=a.obs_norm, window=a.window,
                action_margin=a.action_margin, sets=tuple(a.set))
    command = "python train/imitation_probe.py " + " ".join(argv if argv is not None else sys.argv[1:])
    table = markdown(res, command)
    print(table)
    if a.json:
        write_json(a.json, {"command": command, **res})
    if a.markdown:
        atomic_write_text(a.markdown, table)


if __name__ == "__main__":
    main()
