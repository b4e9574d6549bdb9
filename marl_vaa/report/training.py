"""The training study's page (docs/training.md): provenance, the per-preset tables of every learner beside
the fixed policies (mean and 95% CI over training seeds), the learning curves (the project's one
training-curve plot) and the page's written sections, which a rewrite keeps."""

from __future__ import annotations

from pathlib import Path

from ..runio import atomic_write_text
from .plots import training_curves_figure
from .text import format_mean_ci, provenance

__all__ = ["CURVE_KEYS", "KEEP_MARKER", "training_curves", "write_training_doc"]

#: the quantities of every learning-curve panel (progress.csv columns; SB3 PPO logs entropy and KL too, DDPG,
#: SAC and DQN neither)
CURVE_KEYS = ("reward_mean", "D_dB", "M_dB", "entropy", "approx_kl")
#: the line after which docs/training.md is written by hand; a rewrite keeps it and everything below it
KEEP_MARKER = "<!-- Written by hand from here on: train/training_report.py rewrites the page above this line only. -->"

SETUP_NOTE = (
    "**Which setup this page measures.** Every learner trained on one fixed scenario (moderate Dryden, 5 m/s "
    "mean wind, position hold) and evaluated on held-out episodes of the same scenario. The algorithm comparison "
    "in [results.md](results.md) (and the earlier paper-setting one, [results_paper.md](results_paper.md)) trains "
    "on *randomised* wind and evaluates over a grid of winds; rankings can differ between the pages because one "
    "fixed wind is an easier task for the centralised learners. Read results.md for rankings, this page for how "
    "each learner learns.")
COLUMNS_NOTE = (
    "Columns: D and reward, higher is better; M (maximum sidelobe level relative to the beam toward the BS), "
    "lower is better, and M > 0 dB means some sidelobe is stronger than the beam toward the base station; "
    "recovery fraction = (D - D_static) / (D_oracle - D_static), 1 = the per-step amplitude optimum; "
    "env steps, train s and env-steps/s are the mean over a learner's runs (train s is wall time on a shared "
    "machine: it moves with the load, the env steps do not); latency in ms per decision, lower is better.")
CURVES_NOTE = (
    "Learning curves: training-time (sampled) actions on the training scenario, against env steps; thin: each "
    "seed's rolling mean, bold: their mean; dashed: the fixed policies' evaluated D. The entropy is of each "
    "learner's own action distribution (per UAV for MAPPO and the shared-parameter PPO-LA, over all N weights for "
    "the flat PPO-LA and SB3 PPO), so compare a curve's trend, not levels across learners; DDPG, SAC and DQN log "
    "no entropy or KL of a policy update, and `beamgrad` has neither: it is the model-based learner (MAPPO's actor "
    "trained by the beam model's gradient, told the true positions of the hold in training), a reference beside "
    "the model-free ones.")


def training_curves(curves: dict, preset: str, path: Path, references: dict | None = None) -> bool:
    """The study's learning curves of ``preset`` ({learner: [progress rows per seed]}) against env steps, the
    seeds' mean bold; ``references``: {fixed policy: evaluated D (dB)} drawn on the D panel."""
    return training_curves_figure(curves, path, f"learning curves on {preset} (moderate Dryden, position hold); "
                                  "training-time (sampled) actions; thin: each seed, bold: mean over seeds",
                                  keys=CURVE_KEYS, x_keys=("env_steps",), references=references, seed_mean=True)


def _est(entry: dict, key: str, digits: int = 2) -> str:
    e = entry["estimates"].get(key) or {}
    return format_mean_ci(e.get("mean"), e.get("ci"), digits)


def _runs_mean(entry: dict, key: str):
    vals = [r[key] for r in entry.get("runs", {}).values() if r.get(key)]
    return sum(vals) / len(vals) if vals else None


def _row(name: str, entry: dict) -> str:
    steps, wall = _runs_mean(entry, "env_steps"), _runs_mean(entry, "wall_time_s")
    per_seed = " / ".join(f"{v:.2f}" for v in entry["per_seed"].values()) if entry["learned"] else "-"
    cells = [name, _est(entry, "D_dB"), _est(entry, "M_dB"), _est(entry, "M_refined_dB"), _est(entry, "M_heldout_dB"),
             _est(entry, "reward", 3), _est(entry, "recovery_fraction"), per_seed,
             f"{steps:,.0f}" if steps else "-", f"{wall:.0f}" if wall else "-",
             f"{steps / wall:,.0f}" if steps and wall else "-",
             f"{entry['estimates']['latency_ms_per_decision']['mean']:.4f}"]
    return "| " + " | ".join(cells) + " |"


def _mean(pols: dict, name: str, key: str):
    return (pols.get(name) or {}).get("estimates", {}).get(key, {}).get("mean")


def _lines(pols: dict) -> list[str]:
    """The lines under a preset's table: each learner against the phase rule, and the runs a cap stopped."""
    lines = []
    pr = _mean(pols, "phase_rule", "D_dB")
    for name, e in pols.items():
        if not e["learned"] or pr is None:
            continue
        d = _mean(pols, name, "D_dB")
        ci = e["estimates"]["D_dB"]["ci"]
        rel = "above" if d - ci > pr else "below" if d + ci < pr else "level with (the CI includes it)"
        lines.append(f"- {name}: D {d:.2f} ± {ci:.2f} dB against the phase rule's {pr:.2f}: {rel}; recovery "
                     f"fraction {_mean(pols, name, 'recovery_fraction'):.2f}.")
    capped = [f"{name} seed {seed}" for name, e in pols.items() for seed, r in e.get("runs", {}).items()
              if r.get("stop", "").startswith("wall-time cap")]
    if capped:
        lines.append(f"- Stopped by the wall-time cap before their env-step budget (not reproducible): {', '.join(capped)}.")
    return lines


def _budgets(results: dict) -> str:
    """One sentence of every learner's env-step budget (from its runs; the same on every preset here)."""
    seen = {}
    for res in results.values():
        for name, e in res["policies"].items():
            steps = [r.get("env_steps") for r in e.get("runs", {}).values() if r.get("env_steps")]
            if e["learned"] and steps and name not in seen:
                seen[name] = (max(steps), len(e["runs"]))
    return "Budgets (env steps per run) and seeds: " + "; ".join(f"{n} {s:,} ({k} seeds)" for n, (s, k) in seen.items()) + "."


def _kept_tail(doc: Path) -> list[str]:
    """The page's written sections: the marker line and everything below it ([] for a page without it)."""
    try:
        text = doc.read_text()
    except OSError:
        return []
    i = text.find(KEEP_MARKER)
    return text[i:].rstrip("\n").split("\n") if i >= 0 else []


def write_training_doc(results: dict, command: str, episodes: int, refined_episodes: int, torch_threads: int,
                       doc: Path, eval_seed: int, experiment: str) -> None:
    """Write the generated part of docs/training.md from the study's results
    (:func:`marl_vaa.experiments.training_study.study_results`) and keep the written part (from
    :data:`KEEP_MARKER` on); ``command``: the command named in the provenance header; ``experiment``: the
    experiment file; the learning curves go beside the page as training_curves_<preset>.png."""
    L = ["# Training results", "",
         provenance(command, torch_threads) + f" Experiment `{experiment}`: every learner trained with several seeds "
         f"and budgets in env steps, evaluated on the same {episodes} held-out episodes (seed {eval_seed}) as the fixed "
         "policies, with deterministic actions (Beta mean / SB3 deterministic predict). ± is the 95% confidence "
         "interval (Student t) over the training seeds for a learned policy and over the evaluation episodes for a "
         "fixed one.", "",
         _budgets(results), "",
         "Scenario: the env block of configs/<algo>-<preset>.yaml: moderate Dryden turbulence (W20 = 15.4 m/s) on a "
         "5 m/s mean wind, position-hold motion, reward `db` = D_dB - M_dB - p0, M on the 4096-direction antipodal "
         "Fibonacci sampler; " + (f"M refined = the refined search (docs/model.md section 3) and M held-out = a "
                                  "randomly rotated 4096-point Fibonacci set, both at the last step of the first "
                                  f"{refined_episodes} episodes." if refined_episodes else
                                  "M refined and M held-out not measured (`eval.refined_episodes: 0`)."), "",
         "Why gamma = 0: the weights do not change where the UAVs fly or what they observe next, so the problem is a "
         "contextual bandit and any discount has the same optimal policy; gamma = 0 removes the variance of "
         "future rewards from the advantage. Truncation bootstrapping, GAE and the recurrent machinery are still "
         "exercised and tested (tests/test_ppo.py) and matter when gamma > 0.", "", SETUP_NOTE, "", COLUMNS_NOTE, "",
         CURVES_NOTE, ""]
    for preset, res in results.items():
        pols = res["policies"]
        refs = {n: _mean(pols, n, "D_dB") for n, e in pols.items() if not e["learned"]}
        training_curves(res["curves"], preset, doc.parent / f"training_curves_{preset}.png", references=refs)
        L += [f"## {preset}", "", f"![learning curves](training_curves_{preset}.png)", "",
              "| policy | D (dB) | M train sampler (dB) | M refined (dB) | M held-out (dB) | reward (db) | recovery "
              "fraction | D per seed (dB) | env steps | train s | env-steps/s | latency (ms/decision) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        L += [_row(name, e) for name, e in pols.items()] + [""] + _lines(pols) + [""]
    L += ["## What limits the results", "",
          "- The amplitude-only ceiling: the oracle row is the best any policy can do at each instant with the "
          "calibrated phases (docs/model.md, section 4); under moderate turbulence a UAV moves 0.08 m RMS per 0.5 s "
          "step, 0.8 of a wavelength (delta_i changes by 1.23 rad RMS per step, docs/model.md Appendix A.1), so the "
          "phases at the BS are effectively random and even the oracle stays far below full coherence (9.03 / 12.04 dB).",
          "- Decentralised policies see only their own phase error: the local rule w_i = max(0, cos delta_i) is "
          "close to what a per-UAV policy can reach; going beyond it needs the others' phases (PPO-LA, oracle).",
          "- Budgets: the learning curves show whether a run was still improving when its env-step budget ended; "
          "longer budgets for single learners are measured in the sections below.", ""]
    tail = _kept_tail(doc)
    L += tail or [KEEP_MARKER]
    atomic_write_text(doc, "\n".join(L) + "\n")
    print(f"wrote {doc}")
