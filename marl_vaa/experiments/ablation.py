"""Learner ablations: variants x seeds trained at one env-step budget on one preset, evaluated on the
same held-out episodes, into an ablation table (mean and 95% CI over seeds).

    python -m marl_vaa.experiments.ablation --preset realistic-8 --variants mappo,mappo-mlp,ippo \\
        --seeds 0,1,2 --env-steps 400000 --episodes 16 --out out/ablation-realistic-8

A variant is a training config (``configs/<config>-<preset>.yaml``) plus ``--set`` overrides
(:data:`VARIANTS`). Every run is step-budgeted (``train.total_env_steps``; the wall-time cap is lifted),
so the same command gives the same numbers on CPU. Output folder: ``runs/<variant>-<preset>-s<seed>/``
(one training run each, with ``tb/``: ``tensorboard --logdir OUT/runs`` shows one named curve per
variant and seed), ``evals/<variant>-<preset>-s<seed>.json`` (its held-out evaluation), ``results.json``
and ``table.md``. Running the command again reuses finished runs and evaluations, resumes an unfinished
run from its checkpoint, and refuses a finished run trained with another config; with ``--extend``, a
finished run whose config differs only in a smaller env-step budget continues from its final checkpoint
instead (the same numbers as a run trained with the larger budget from the start, for every schedule that
does not depend on the budget).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from ..config import EnvConfig
from ..evaluate import EVAL_SEED, evaluate_policy, mean_ci, resolve_policy
from ..physics.beam import OFF_WEIGHT, SILENT_FRACTION
from ..runio import atomic_write_text, exclusive, read_progress, write_json
from ..train import literal_run_dir, load_train_config, read_config_dir, train
from .runs import Trainer, plan_run, run_meta

__all__ = ["Variant", "VARIANTS", "run_ablation", "ablation_table", "curve_table", "main"]


@dataclass(frozen=True)
class Variant:
    """A learner variant: the training config ``<config>-<preset>.yaml`` with ``sets`` applied."""

    name: str
    config: str
    sets: tuple[str, ...]
    question: str  #: what the variant tests, for the table


VARIANTS: dict[str, Variant] = {v.name: v for v in (
    Variant("mappo", "mappo", (), "MAPPO: shared LSTM actor over local rows, centralised LSTM critic"),
    Variant("mappo-mlp", "mappo", ("train.recurrent=false",), "memory: MLP of the same width instead of the LSTMs"),
    Variant("mappo-window", "mappo", ("train.window=16",),
            "memory: the last 16 inputs (8 s) read at once by an MLP of the same width instead of the LSTMs"),
    Variant("mappo-no-wind", "mappo", ("train.wind_input=zeros",), "wind information: the actor's wind estimate zeroed"),
    Variant("mappo-noisy-wind", "mappo", ("env.wind_speed_noise=5.0", "env.wind_direction_noise=1.5"),
            "wind information: 5 m/s / 1.5 rad white noise on the shared wind estimate (training and evaluation)"),
    Variant("ippo", "mappo", ("train.critic=local",), "credit assignment: local critic over the UAV's own row (IPPO)"),
    Variant("ippo-difference", "mappo", ("train.critic=local", "env.agent_reward=difference"),
            "credit assignment: IPPO learning each UAV's difference reward (the reward minus D without that UAV)"),
    Variant("mappo-phasor", "mappo", ("env.shared=phasor",), "sharing: the swarm's mean phasor besides the centroid"),
    Variant("mappo-d-reward", "mappo", ("env.sidelobe_weight=0.0",),
            "objective: trained on D alone (sidelobe_weight 0), scored on the same D / M reward"),
    Variant("mappo-phasor-d-reward", "mappo", ("env.shared=phasor", "env.sidelobe_weight=0.0"),
            "objective and sharing: the mean phasor, trained on D alone"),
    Variant("mappo-anneal", "mappo", ("train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]",),
            "objective: shaped by M (w = 1) to 100k env steps, then w falls linearly to D alone (w = 0) by 200k"),
    Variant("mappo-phasor-anneal", "mappo", ("env.shared=phasor",
                                             "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "objective and sharing: the mean phasor, shaped by M, then D alone (as mappo-anneal)"),
    Variant("mappo-filter", "mappo", ("env.observe_filter=true",
                                      "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering: mappo-anneal given kalman_rule's filtered expected phasor over the hold as two more inputs"),
    Variant("mappo-phasor-filter", "mappo", ("env.shared=phasor", "env.observe_filter=true",
                                             "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering and sharing: mappo-phasor-anneal given the filtered expected phasor (kalman_consensus_rule's "
            "input)"),
    Variant("mappo-aux", "mappo", ("train.aux_phasor=0.5",
                                   "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering, learnt: mappo-anneal with an auxiliary loss (weight 0.5) fitting the actor's features to each "
            "UAV's true phasor over the hold (a training-only target)"),
    Variant("mappo-aux-2", "mappo", ("train.aux_phasor=2.0",
                                     "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering, learnt: mappo-aux with four times the auxiliary loss's weight (2.0)"),
    Variant("mappo-phasor-aux", "mappo", ("env.shared=phasor", "train.aux_phasor=0.5",
                                          "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering, learnt, and sharing: mappo-phasor-anneal with the auxiliary loss (the phasor rotated by the "
            "swarm's phase)"),
    Variant("mappo-phasor-aux-estimate", "mappo", ("env.shared=phasor", "train.aux_phasor=0.5",
                                                   "train.aux_phasor_frame=estimate",
                                                   "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering, learnt, and sharing: mappo-phasor-aux with the target rotated by the UAV's shared estimate "
            "psi_hat_i (the phase it observes) instead of the swarm's true phase"),
    Variant("mappo-phasor-aux-estimate-2", "mappo", ("env.shared=phasor", "train.aux_phasor=2.0",
                                                     "train.aux_phasor_frame=estimate",
                                                     "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering, learnt, and sharing: mappo-phasor-aux-estimate with four times the auxiliary loss's weight "
            "(2.0)"),
    Variant("mappo-phasor-aux-frame", "mappo", ("env.shared=phasor", "env.phase_frame=shared", "train.aux_phasor=0.5",
                                                "train.aux_phasor_frame=estimate",
                                                "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "input frame: mappo-phasor-aux-estimate with the UAV's own phase inputs rotated by its shared phase "
            "psi_hat_i (phase_frame: shared)"),
    Variant("mappo-phasor-aux-both", "mappo", ("env.shared=phasor", "env.phase_frame=both", "train.aux_phasor=0.5",
                                               "train.aux_phasor_frame=estimate",
                                               "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "input frame: mappo-phasor-aux-estimate with the phase inputs in both frames, the phase centre's and "
            "rotated by the shared phase psi_hat_i (phase_frame: both)"),
    Variant("mappo-phasor-filter-frame", "mappo", ("env.shared=phasor", "env.observe_filter=true",
                                                   "env.phase_frame=shared",
                                                   "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "input frame: mappo-phasor-filter with the phase and filter inputs rotated by the shared phase psi_hat_i "
            "(phase_frame: shared; max(0, kf_re) is then kalman_consensus_rule's weight)"),
    Variant("mappo-predictor", "mappo", ("train.aux_phasor=0.5", "train.aux_phasor_net=predictor",
                                         "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering, learnt apart: mappo-aux with the phasor regression in a separate recurrent predictor whose "
            "prediction the actor reads, no policy gradient reaching it"),
    Variant("mappo-prior", "mappo", ("train.aux_phasor=0.5", "train.aux_phasor_net=predictor",
                                     "train.actor_prior=prediction",
                                     "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering, learnt apart, acted on as kalman_rule does: mappo-predictor with the actor's Beta centred on "
            "the predictor's weight max(0, Re) (an untrained actor is that rule), corrected by the policy gradient"),
    Variant("mappo-phasor-predictor", "mappo", ("env.shared=phasor", "env.phase_frame=both", "train.aux_phasor=0.5",
                                                "train.aux_phasor_frame=estimate", "train.aux_phasor_net=predictor",
                                                "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering, learnt apart: mappo-phasor-aux-both with the phasor regression in a separate recurrent "
            "predictor whose prediction (rotated by psi_hat_i) the actor reads, no policy gradient reaching it"),
    Variant("mappo-phasor-prior", "mappo", ("env.shared=phasor", "env.phase_frame=both", "train.aux_phasor=0.5",
                                            "train.aux_phasor_frame=estimate", "train.aux_phasor_net=predictor",
                                            "train.actor_prior=prediction",
                                            "train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]"),
            "filtering, learnt apart, acted on as the rules do: mappo-phasor-predictor with the actor's Beta centred on "
            "the predictor's weight max(0, Re) (an untrained actor is that rule), corrected by the policy gradient"),
    Variant("beamgrad", "beamgrad", (), "model-based: MAPPO's actor trained by the beam model's gradient"),
    Variant("beamgrad-phasor", "beamgrad", ("env.shared=phasor",), "model-based, with the swarm's mean phasor shared"),
    Variant("beamgrad-d", "beamgrad", ("env.sidelobe_weight=0.0",), "model-based, trained on D alone"),
    Variant("beamgrad-phasor-d", "beamgrad", ("env.shared=phasor", "env.sidelobe_weight=0.0"),
            "model-based, the mean phasor shared, trained on D alone"),
    Variant("ppo_la", "ppo_la", (), "the paper's PPO-LA: one flat centralised LSTM actor emitting N weights"),
    Variant("ppo_la-shared", "ppo_la_shared", (), "centralised shared-parameter actor, mean pooling"),
    Variant("ppo_la-shared-attention", "ppo_la_shared", ("train.pool=attention",),
            "centralised shared-parameter actor, attention pooling"),
    Variant("ppo_la-shared-linear-lr", "ppo_la_shared", ("train.lr_schedule=linear",),
            "centralised shared-parameter actor, mean pooling, step size falling linearly to 0 at the budget"),
    Variant("ppo_la-shared-anneal", "ppo_la_shared", ("train.sidelobe_weight_schedule=[[100000, 1.0], [200000, 0.0]]",),
            "centralised shared-parameter actor, mean pooling, shaped by M, then D alone (as mappo-anneal)"),
)}
REFERENCES = ("static", "phase_rule", "oracle")  #: fixed policies evaluated beside the variants
METRICS = ("D_dB", "M_dB", "reward", "recovery_fraction")
#: learning-curve columns of progress.csv summarised over the last CURVE_TAIL updates of each run
CURVE_KEYS = ("D_dB", "M_dB", "entropy", "approx_kl", "explained_variance", "action_std")
CURVE_TAIL = 5


def _label(variant: str, preset: str, seed: int) -> str:
    return f"{variant}-{preset}-s{seed}"


def variant_config(variant: Variant, preset: str, seed: int, env_steps: int, run_dir: Path,
                   sets: tuple[str, ...] = (), configs: Optional[Path] = None):
    """The validated training config of one run: the variant's config and overrides, then ``sets``, the
    seed, the step budget (no wall-time cap) and the run directory."""
    path = Path(configs or read_config_dir()) / f"{variant.config}-{preset}.yaml"
    if not path.is_file():
        raise ValueError(f"variant {variant.name} needs the training config {path}, which does not exist")
    return load_train_config(path, sets=list(variant.sets) + list(sets) + [
        f"seed={seed}", f"train.total_env_steps={env_steps}", "train.max_wall_time_s=1000000000.0", f"run_dir={literal_run_dir(run_dir)}"])


def reference_env(preset: str, env_steps: int, out: Path, sets: tuple[str, ...] = (),
                  configs: Optional[Path] = None) -> EnvConfig:
    """The base scenario the references are evaluated on: the ``mappo-<preset>.yaml`` env with ``sets`` applied,
    its ``train.`` keys left out (they shape the variants' learners, and one valid for a variant, such as
    ``train.aux_phasor_until``, may not be for the plain recipe this env is read from)."""
    env_sets = tuple(x for x in sets if not x.strip().startswith("train."))
    return variant_config(VARIANTS["mappo"], preset, 0, env_steps, Path(out) / "runs" / "unused", env_sets,
                          configs).env_config()


def ensure_run(tc, log: Callable[[str], None] = print, trainer: Trainer = train, extend: bool = False) -> Path:
    """Train ``tc`` into its run directory unless a finished run with the same config is there (an
    unfinished run with a checkpoint is resumed; one whose checkpoint holds another config is refused). With
    ``extend``, a finished run that differs only in a smaller env-step budget continues from its final
    checkpoint to ``tc``'s (its policy file is replaced). Returns the policy file."""
    run_dir = tc.resolved_run_dir()
    action, old = plan_run(run_dir, tc, extend, refuse_stale_checkpoint=True)
    if action == "reuse":
        log(f"[train] {run_dir.name}: finished run reused")
        return run_dir / "policy.pt"
    t0 = time.perf_counter()
    if action in ("extend", "resume"):
        log(f"[train] {run_dir.name}: " + (f"extending from {old} to {tc.ppo_config().total_env_steps} env steps"
                                           if action == "extend" else "resuming from its checkpoint"))
        path = trainer(tc, resume_dir=run_dir, progress=False)
    else:
        log(f"[train] {run_dir.name}: training {tc.ppo_config().total_env_steps} env steps")
        path = trainer(tc, progress=False, overwrite=True)  # an unfinished run without a checkpoint starts again
    log(f"[train] {run_dir.name}: done in {time.perf_counter() - t0:.0f} s")
    return Path(path)


def _same_key(cached: Optional[dict], key: dict) -> bool:
    """Whether a cached evaluation's key is ``key``; an env field the cached key lacks (added to EnvConfig after
    it was written) matches its default."""
    if not isinstance(cached, dict) or set(cached) != set(key):
        return False
    default = json.loads(json.dumps(EnvConfig().to_dict(), default=str))
    env = {**{k: v for k, v in default.items() if k not in cached.get("env", {})}, **cached.get("env", {})}
    return {**cached, "env": env} == key


def _evaluate_cached(name: str, policy_spec, env_cfg, episodes: int, path: Path, log, evaluate) -> dict:
    key = {"policy": str(policy_spec), "episodes": episodes, "seed": EVAL_SEED, "env": env_cfg.to_dict(),
           "env_steps": run_meta(Path(policy_spec).parent).get("env_steps") if str(policy_spec).endswith(".pt") else None}
    with exclusive(path):  # per-seed processes sharing ``out`` evaluate a reference once, the others wait for it
        if path.is_file():
            cached = json.loads(path.read_text())
            if _same_key(cached.get("key"), json.loads(json.dumps(key, default=str))):
                return cached["summary"]
        t0 = time.perf_counter()
        summary = evaluate(resolve_policy(str(policy_spec)), env_config=env_cfg, episodes=episodes,
                           refined_episodes=0, keep_steps=False)["summary"]
        write_json(path, {"key": key, "summary": summary})
    log(f"[eval] {name}: D {summary['D_dB']:.2f} dB, M {summary['M_dB']:.2f} dB, reward {summary['reward']:.3f} "
        f"({time.perf_counter() - t0:.0f} s)")
    return summary


def run_ablation(preset: str, variants: list[str], seeds: list[int], env_steps: int, episodes: int, out: Path,
                 sets: tuple[str, ...] = (), references: tuple[str, ...] = REFERENCES, configs: Optional[Path] = None,
                 log: Callable[[str], None] = print, trainer: Trainer = train,
                 evaluate: Callable[..., dict] = evaluate_policy, extend: bool = False) -> dict:
    """Train (or reuse) every variant x seed, evaluate each on the same ``episodes`` held-out episodes
    (seed ``EVAL_SEED``) of its own scenario, and the ``references`` on the base scenario (the
    ``mappo-<preset>.yaml`` env). ``extend``: continue finished runs of ``out`` trained with a smaller
    ``env_steps`` (otherwise the same config) to ``env_steps`` instead of refusing them. Returns {"variants": {name: {"seeds": {seed: summary}, "train": [...]}},
    "references": {name: summary}}."""
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        raise ValueError(f"unknown variant(s) {bad}; allowed: {', '.join(VARIANTS)}")
    out = Path(out)
    res: dict = {"variants": {}, "references": {}}
    tcs = {(v, s): variant_config(VARIANTS[v], preset, s, env_steps, out / "runs" / _label(v, preset, s), sets, configs)
           for v in variants for s in seeds}  # validate every config before training anything
    base = reference_env(preset, env_steps, out, sets, configs)  # the references' scenario, checked up front too
    for v in variants:
        entry = res["variants"].setdefault(v, {"seeds": {}, "train": []})
        for s in seeds:
            tc = tcs[(v, s)]
            policy = ensure_run(tc, log, trainer, extend)
            meta = run_meta(policy.parent)
            tail = read_progress(policy.parent)[-CURVE_TAIL:]
            entry["train"].append({"seed": s, "env_steps": meta.get("env_steps"), "wall_time_s": meta.get("wall_time_s"),
                                   "curve_tail": {k: sum(float(r[k]) for r in tail) / len(tail)
                                                  for k in CURVE_KEYS if tail and all(math.isfinite(r.get(k, math.nan)) for r in tail)}})
            entry["seeds"][s] = _evaluate_cached(_label(v, preset, s), policy, tc.env_config(), episodes,
                                                 out / "evals" / f"{_label(v, preset, s)}.json", log, evaluate)
    for r in references:
        res["references"][r] = _evaluate_cached(r, r, base, episodes, out / "evals" / f"{r}-{preset}.json", log, evaluate)
    return res


def _cell(values: list[float], fmt: str) -> str:
    m, ci = mean_ci(values)
    if m != m:  # nan
        return "-"
    return (fmt % m) + ("" if ci != ci else " ± " + (fmt % ci))


def ablation_table(res: dict) -> str:
    """Markdown table: one row per variant (mean ± 95% CI over seeds of the held-out means), then the references."""
    head = ("| variant | what it tests | D (dB) | M (dB) | reward | recovery | seeds | env steps | train s / run |\n"
            "|---|---|---|---|---|---|---|---|---|\n")
    rows = []
    for name, e in res["variants"].items():
        per = list(e["seeds"].values())
        cells = [_cell([p[k] for p in per], "%.3f" if k == "recovery_fraction" else "%.2f") for k in METRICS]
        steps = sorted({t["env_steps"] for t in e["train"]})
        wall = sum(t["wall_time_s"] or 0.0 for t in e["train"]) / max(len(e["train"]), 1)
        rows.append(f"| {name} | {VARIANTS[name].question} | " + " | ".join(cells) +
                    f" | {len(per)} | {', '.join(map(str, steps))} | {wall:.0f} |")
    for name, p in res["references"].items():
        cells = [("%.3f" if k == "recovery_fraction" else "%.2f") % p[k] for k in METRICS]
        rows.append(f"| {name} | fixed policy (reference) | " + " | ".join(cells) + " | - | - | - |")
    silent = [f"{name} seed {s} ({p['off_fraction']:.0%})" for name, e in res["variants"].items()
              for s, p in e["seeds"].items() if p.get("off_fraction", 0.0) >= SILENT_FRACTION]
    note = ("\nNearly silent (the policy switches off at least "
            f"{SILENT_FRACTION:.0%} of the UAVs on the held-out episodes, weight < {OFF_WEIGHT}): {', '.join(silent)}.\n"
            if silent else "")
    return head + "\n".join(rows) + "\n" + note


def curve_table(res: dict) -> str:
    """Markdown table of the end of each variant's learning curves: the mean over the last ``CURVE_TAIL``
    updates of the training D and M (dB, sampled actions), the policy entropy, the approximate KL per
    update, the critic's explained variance and the mean per-weight Beta std (mean ± 95% CI over seeds)."""
    head = ("| variant | train D (dB) | train M (dB) | entropy | approx KL | explained variance | action std |\n"
            "|---|---|---|---|---|---|---|\n")
    rows = []
    for name, e in res["variants"].items():
        tails = [t.get("curve_tail", {}) for t in e["train"]]
        cells = [_cell([t[k] for t in tails if k in t], "%.2f" if k in ("D_dB", "M_dB", "entropy") else "%.4f")
                 for k in CURVE_KEYS]
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return head + "\n".join(rows) + "\n"


def _ints(text: str, what: str) -> list[int]:
    try:
        vals = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"{what} must be comma-separated integers, got {text!r}") from None
    if not vals:
        raise ValueError(f"{what} must name at least one integer, got {text!r}")
    return vals


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (plain-text help, every option with its default)."""
    first, rest = __doc__.split("\n\n", 1)
    rest = re.sub(r":\w+:`([^`]+)`", r"\1", rest).replace("``", "")  # plain text, no reST markup
    p = argparse.ArgumentParser(prog="python -m marl_vaa.experiments.ablation", description=first, epilog=rest,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="realistic-8", help="environment preset of the training configs (default: realistic-8)")
    p.add_argument("--variants", default="mappo,mappo-mlp,mappo-no-wind,ippo,mappo-phasor",
                   help=f"comma-separated variants; allowed: {', '.join(VARIANTS)} (default: %(default)s)")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated training seeds (default: %(default)s)")
    p.add_argument("--env-steps", type=int, default=400_000, help="env-step budget of every run (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=16, help="held-out evaluation episodes (default: %(default)s)")
    p.add_argument("--references", default=",".join(REFERENCES),
                   help="comma-separated fixed policies evaluated beside the variants, or '' (default: %(default)s)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override for every run, dotted keys, YAML values, repeatable, e.g. --set train.num_envs=16 "
                        "(default: none)")
    p.add_argument("--out", default=None, help="output folder (default: out/ablation-<preset>)")
    p.add_argument("--extend", action="store_true",
                   help="continue the finished runs of --out that were trained with a smaller --env-steps (and "
                        "otherwise the same config) from their final checkpoint to --env-steps, exactly as if "
                        "trained with it from the start, instead of refusing them; their policy files are "
                        "replaced, so copy the folder first to keep the shorter runs (default: off)")
    return p


def main(argv=None) -> None:
    """Command-line entry point; a user mistake exits with one line naming it."""
    from ..algos.policies import POLICY_NAMES

    a = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    try:
        variants = [v.strip() for v in a.variants.split(",") if v.strip()]
        seeds = _ints(a.seeds, "--seeds")
        refs = tuple(r.strip() for r in a.references.split(",") if r.strip())
        bad = [r for r in refs if r not in POLICY_NAMES]
        if bad:
            raise ValueError(f"unknown reference policy {bad}; allowed: {', '.join(POLICY_NAMES)}")
        if a.env_steps < 1 or a.episodes < 1:
            raise ValueError(f"--env-steps and --episodes must be >= 1, got {a.env_steps} and {a.episodes}")
        out = Path(a.out or f"out/ablation-{a.preset}")
        res = run_ablation(a.preset, variants, seeds, a.env_steps, a.episodes, out, tuple(a.set), refs,
                           extend=a.extend)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"ablation: {e}")
    wall = time.perf_counter() - t0
    command = "python -m marl_vaa.experiments.ablation " + " ".join(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))
    res.update({"command": command, "wall_time_s": wall, "preset": a.preset, "env_steps": a.env_steps,
                "episodes": a.episodes, "eval_seed": EVAL_SEED})
    write_json(out / "results.json", res)
    text = (f"# Ablation on {a.preset}: {a.env_steps} env steps per run, {len(seeds)} seed(s), {a.episodes} held-out "
            f"episodes\n\nCommand: `{command}` (wall time of this invocation: {wall:.0f} s; runs and evaluations it "
            "reused from an earlier invocation take no time here, their training time is in the table).\n"
            "Each cell: mean ± 95% CI (Student t) over seeds of the per-run held-out means (no CI with one seed); "
            "recovery = (D - D_static) / (D_oracle - D_static) in dB.\n\n" + ablation_table(res) +
            f"\nEnd of the learning curves (progress.csv, mean over the last {CURVE_TAIL} updates of each run):\n\n"
            + curve_table(res))
    atomic_write_text(out / "table.md", text)
    print(text)


if __name__ == "__main__":
    main()
