"""``marl-vaa quickstart``: the main job on the default scenario, in a few minutes on 2 busy cores.

Trains MAPPO (decentralised, shared LSTM actor + centralised critic) and PPO-LA (the paper's
centralised LSTM PPO) on paper-8 with moderate Dryden turbulence and position hold for a budget of
env steps each (a wall-time cap is only a safety net and is reported when it fires), then evaluates
them beside ``static``, ``phase_rule`` and ``oracle`` on the same held-out episodes, prints a table,
warns about any learned policy that recovered (almost) nothing, and writes
``out/quickstart/quickstart.png``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import torch

from .artifacts import check_folder, read_progress, run_meta
from .evaluate import EVAL_SEED, evaluate_policy, other_evaluation, reference_trace, resolve_policy, write_results
from .report.quickstart import quickstart_figure, summary_table
from .train import DEFAULT_TORCH_THREADS, RunDirError, literal_run_dir, load_train_config, read_config_dir, train

#: env steps per algorithm: MAPPO learns most of the phase rule's recovery by ~100k (docs/training.md);
#: PPO-LA runs ~2x more env steps per second. Both take ~2-3 min on one busy core.
ENV_STEPS = {"mappo": 64_000, "ppo_la": 96_000}
UNDERTRAINED_RECOVERY = 0.1  #: a learned policy recovering less than this share of the oracle's gain is flagged


def _reuse_or_claim(tc, run_dir: Path, overwrite: bool, log=print) -> str:
    """'reuse' (a finished run of this exact config), 'resume' (an unfinished one with a checkpoint) or
    'new'; a different earlier run is refused unless ``overwrite``."""
    saved = run_dir / "config.yaml"
    if overwrite or not saved.is_file():
        return "new"
    from .experiments.runs import config_diff

    diff = config_diff(run_dir, tc)
    if diff:
        raise RunDirError(f"{run_dir} holds a quickstart run with other settings (differs in {', '.join(diff)}): pass "
                          f"--overwrite to replace it, or --out DIR to keep it")
    if run_meta(run_dir).get("finished"):
        return "reuse"
    return "resume" if (run_dir / "checkpoints").is_dir() else "new"


def run(env_steps: dict | int | None = None, episodes: int = 10, out: str = "out/quickstart", seed: int = 0,
        refined_episodes: int = 1, minutes: float = 10.0, threads: int = DEFAULT_TORCH_THREADS,
        progress: bool = True, overwrite: bool = False, sets: tuple = (),
        fixed: tuple = ("static", "phase_rule", "oracle")) -> dict:
    """Train both recurrent wirings for ``env_steps`` each (default :data:`ENV_STEPS`; ``minutes``: wall-time
    safety cap per algorithm), evaluate them beside the non-learning policies ``fixed`` (names of
    ``algos.policies.POLICY_NAMES``), print, plot. Returns the summaries (with a ``training`` entry
    per learned policy: env steps, seconds, env-steps/s, stop reason, and ``undertrained``)."""
    from .algos.policies import POLICY_NAMES

    bad = [f for f in fixed if f not in POLICY_NAMES]
    if bad:
        raise ValueError(f"unknown fixed policy {bad[0]!r}; allowed: {', '.join(POLICY_NAMES)}")
    check_folder(out, "--out")
    torch.set_num_threads(int(threads))
    steps = dict(ENV_STEPS) if env_steps is None else (
        {a: int(env_steps) for a in ENV_STEPS} if isinstance(env_steps, int) else {**ENV_STEPS, **env_steps})
    out_dir = Path(out)
    configs = read_config_dir()
    t_start = time.perf_counter()
    plans = {}
    for algo in ("mappo", "ppo_la"):  # check both before training either
        tc = load_train_config(configs / f"{algo}-paper-8.yaml",
                               sets=[f"train.total_env_steps={steps[algo]}", f"train.max_wall_time_s={minutes * 60}",
                                     f"run_dir={literal_run_dir(out_dir / 'runs' / algo)}", f"seed={seed}", f"torch_threads={threads}",
                                     *sets])
        plans[algo] = (tc, _reuse_or_claim(tc, tc.resolved_run_dir(), overwrite))
    print(f"quickstart: paper-8, moderate Dryden turbulence, position hold; {threads} torch thread(s); "
          f"runs in {out_dir / 'runs'}", flush=True)
    training = {}
    env_cfg = None
    for algo, (tc, plan) in plans.items():
        env_cfg = tc.env_config()
        run_dir = tc.resolved_run_dir()
        if plan == "reuse":
            print(f"{algo}: reusing the finished run in {run_dir} (--overwrite trains again)", flush=True)
        else:
            print(f"{algo}: {'resuming' if plan == 'resume' else 'training'} for {steps[algo]:,} env steps "
                  f"(wall-time cap {minutes:g} min) in {run_dir}", flush=True)
            train(tc, resume_dir=run_dir if plan == "resume" else None, progress=progress, overwrite=overwrite)
        meta = run_meta(run_dir)
        wall = float(meta.get("wall_time_s") or 0.0)
        training[algo] = {"env_steps": int(meta.get("env_steps", 0)), "wall_time_s": wall,
                          "env_steps_per_s": meta.get("env_steps", 0) / wall if wall > 0 else float("nan"),
                          "stop_reason": meta.get("stop_reason", "")}
    summaries = {}
    replaced = {name: other for name in (*fixed, "mappo", "ppo_la")
                if (other := other_evaluation(out_dir / "eval" / name, name, env_cfg, episodes, EVAL_SEED))}
    if replaced:  # the quickstart's own evaluations of its runs: said, not silent
        first, more = next(iter(replaced.values())), len(replaced) - 1
        print(f"replacing the earlier evaluations in {out_dir / 'eval'}: {first}"
              f"{f' and {more} more' if more else ''} (this run: {episodes} episodes)", flush=True)
    print(f"evaluating {len(fixed) + 2} policies on {episodes} held-out episodes ...", flush=True)
    ref = reference_trace(env_cfg, episodes=episodes, progress=progress)  # the per-step oracle D, solved once for every policy
    for name in (*fixed, "mappo", "ppo_la"):
        spec = name if name in fixed else str(out_dir / "runs" / name)
        res = evaluate_policy(resolve_policy(spec), env_cfg, episodes=episodes, refined_episodes=refined_episodes,
                              progress=progress, reference=ref)
        write_results(res, out_dir / "eval" / name)
        summaries[name] = res["summary"]
    print(f"\nevaluation: paper-8, moderate Dryden, hold, {episodes} held-out episodes (95% CI over episodes); "
          f"D toward the base station (higher is better), M = max sidelobe level relative to the beam (lower is "
          f"better; M > 0 dB: a sidelobe stronger than the beam); M on {summaries['mappo']['sampler']}, M refined on "
          f"{refined_episodes} episode(s) at the last step; recovery = (D - D_static) / (D_oracle - D_static)")
    print(summary_table(summaries))
    for algo, t in training.items():
        rec = summaries[algo]["recovery_fraction"]
        t["undertrained"] = not (math.isfinite(rec) and rec >= UNDERTRAINED_RECOVERY)
        print(f"{algo}: trained {t['env_steps']:,} env steps in {t['wall_time_s']:.0f} s "
              f"({t['env_steps_per_s']:.0f} env-steps/s); {t['stop_reason']}")
        if t["undertrained"]:
            print(f"undertrained: {algo} recovers {rec:.2f} of the oracle's gain over static (below "
                  f"{UNDERTRAINED_RECOVERY:g}): it learned (almost) nothing in {t['env_steps']:,} env steps; train "
                  f"longer (--env-steps {max(4 * steps[algo], ENV_STEPS[algo])}) and check {out_dir / 'runs' / algo / 'progress.csv'}")
        summaries[algo]["training"] = t
    _plot(summaries, out_dir)
    print(f"wrote {out_dir / 'quickstart.png'}; total {time.perf_counter() - t_start:.0f} s")
    return summaries


def _plot(summaries: dict, out_dir: Path) -> None:
    curves = {algo: [read_progress(out_dir / "runs" / algo)] for algo in ("mappo", "ppo_la")}
    quickstart_figure(summaries, curves, out_dir / "quickstart.png",
                      "marl-vaa quickstart: paper-8, moderate Dryden turbulence, position hold")


HELP_EPILOG = """\
Runs go to OUT/runs/mappo and OUT/runs/ppo_la, evaluations to OUT/eval/<policy>, the figure to
OUT/quickstart.png. Running again reuses finished runs of the same settings and resumes interrupted
ones; other settings need --overwrite or another --out. Another --episodes replaces the evaluations in
OUT/eval (it says so) and keeps the runs."""


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="marl-vaa quickstart", formatter_class=argparse.RawDescriptionHelpFormatter,
                                description="Train MAPPO and PPO-LA briefly on paper-8 (moderate Dryden turbulence, "
                                            "position hold), evaluate them beside static, phase_rule and oracle, "
                                            "print a table and write a figure.", epilog=HELP_EPILOG)
    p.add_argument("--env-steps", type=int, default=None, metavar="N",
                   help=f"training budget per algorithm in env steps (default: mappo {ENV_STEPS['mappo']}, "
                        f"ppo_la {ENV_STEPS['ppo_la']})")
    p.add_argument("--minutes", type=float, default=10.0,
                   help="wall-time cap per algorithm, a safety net reported when it fires (default: 10)")
    p.add_argument("--episodes", type=int, default=10, help="held-out evaluation episodes (default: 10)")
    p.add_argument("--out", default="out/quickstart", metavar="DIR", help="output folder (default: out/quickstart)")
    p.add_argument("--seed", type=int, default=0, help="training seed (default: 0)")
    p.add_argument("--threads", type=int, default=DEFAULT_TORCH_THREADS,
                   help=f"torch threads (default: {DEFAULT_TORCH_THREADS}; faster than 2 on a shared 2-core machine, "
                        "docs/reliability.md)")
    p.add_argument("--overwrite", action="store_true", help="replace earlier runs in OUT (default: reuse or refuse)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (default: progress bars)")
    p.add_argument("--fixed", nargs="+", default=["static", "phase_rule", "oracle"], metavar="POLICY",
                   help="non-learning policies evaluated beside the two learners (default: static phase_rule oracle)")
    a = p.parse_args(argv)
    for name, v, lo in (("--env-steps", a.env_steps, 1), ("--episodes", a.episodes, 1), ("--threads", a.threads, 1)):
        if v is not None and v < lo:
            raise SystemExit(f"marl-vaa quickstart: {name} must be >= {lo}, got {v}")
    if not (a.minutes > 0 and math.isfinite(a.minutes)):
        raise SystemExit(f"marl-vaa quickstart: --minutes must be a number > 0, got {a.minutes}")
    try:
        run(a.env_steps, a.episodes, a.out, a.seed, minutes=a.minutes, threads=a.threads, progress=not a.no_progress,
            overwrite=a.overwrite, fixed=tuple(a.fixed))
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"marl-vaa quickstart: {e}")


if __name__ == "__main__":
    main()
