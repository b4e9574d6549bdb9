"""The training study's page (docs/training.md): provenance, the per-preset tables against the
targets, and the training curves (the project's one training-curve plot)."""

from __future__ import annotations

from pathlib import Path

from ..experiments.training_study import first_crossing
from ..runio import atomic_write_text
from .plots import training_curves_figure
from .text import format_mean_ci, provenance

SETUP_NOTE = (
    "**Which setup this page measures.** One training seed per algorithm, trained and evaluated on one fixed "
    "scenario (moderate Dryden, 5 m/s mean wind, position hold). The algorithm comparison in "
    "[results.md](results.md) trains on *randomised* wind with 3 seeds and evaluates over 15 scenarios; rankings "
    "differ between the two pages (here PPO-LA and DDPG edge past MAPPO on 8 UAVs) because one fixed wind is an "
    "easier task for the centralised learners. Read results.md for rankings, this page for learning curves.")
COLUMNS_NOTE = (
    "Columns: D and reward, higher is better; M (maximum sidelobe level relative to the beam toward the BS), "
    "lower is better, and M > 0 dB means some sidelobe is stronger than the beam toward the base station; "
    "recovery fraction = (D - D_static) / (D_oracle - D_static), 1 = the per-step amplitude optimum; "
    "latency in ms per decision, lower is better.")


def training_curves(curves: dict, preset: str, path: Path) -> bool:
    """The study's training curves of ``preset`` against env steps and wall time (one run per algorithm)."""
    return training_curves_figure({a: [rows] for a, rows in curves.items()}, path,
                                  f"training curves on {preset} (moderate Dryden, position hold); training-time "
                                  "(stochastic) actions; thin: raw progress rows, bold: rolling mean",
                                  x_keys=("env_steps", "wall_time_s"))


def _targets(res: dict, ev: dict) -> list[str]:
    pr = ev.get("phase_rule")
    targets = []
    if pr and "mappo" in ev:
        m = ev["mappo"]
        beat = m["reward"] > pr["reward"]
        within = m["D_dB"] >= pr["D_dB"] - 0.3
        targets.append(f"- MAPPO beats `phase_rule` on mean reward: **{'met' if beat else 'missed'}** "
                       f"({m['reward']:.3f} vs {pr['reward']:.3f}); within 0.3 dB of it on D: "
                       f"**{'met' if within else 'missed'}** ({m['D_dB']:.2f} vs {pr['D_dB']:.2f} dB); "
                       f"stretch 75% recovery: **{'met' if m['recovery_fraction'] >= 0.75 else 'missed'}** "
                       f"({m['recovery_fraction']:.0%}).")
    if "ppo_la" in ev:
        rf = ev["ppo_la"]["recovery_fraction"]
        targets.append(f"- PPO-LA >= 90% recovery fraction: **{'met' if rf >= 0.9 else 'missed'}** ({rf:.0%}).")
    if "supersuit_ppo_curve" in res and pr:
        lvl = pr["D_dB"]
        t_m = first_crossing(res["curves"].get("mappo", []), "D_dB", lvl)
        t_s = first_crossing(res["supersuit_ppo_curve"], "D_dB", lvl)
        desc = lambda t: f"{t[1]:.0f} s ({t[0]:.0f} env steps)" if t else "not reached within the budget"
        ratio = (t_s[1] / t_m[1]) if (t_m and t_s) else None
        last_s = res["supersuit_ppo_curve"][-1] if res["supersuit_ppo_curve"] else None
        extra = "" if t_s else (f"; SB3+SuperSuit reached D {last_s['D_dB']:.2f} dB after {last_s['wall_time_s']:.0f} s "
                                f"({last_s['env_steps']:.0f} env steps)" if last_s else "")
        if ratio:
            verdict = f"{'met' if ratio >= 5 else 'missed'} ({ratio:.1f}x)"
        elif t_m and last_s:
            lower = last_s["wall_time_s"] / t_m[1]
            verdict = (f"met (at least {lower:.1f}x)" if lower >= 5 else
                       f"undecided: at least {lower:.1f}x, since SB3 + SuperSuit had not reached the level when its "
                       f"{last_s['wall_time_s']:.0f} s budget ended")
        else:
            verdict = "not measurable (MAPPO did not reach the level)"
        mappo_rows = res["curves"].get("mappo", [])
        thr = ""
        if mappo_rows and last_s:
            m_sps = mappo_rows[-1]["env_steps"] / mappo_rows[-1]["wall_time_s"]
            s_sps = last_s["env_steps"] / last_s["wall_time_s"]
            thr = (f" Training throughput in the same run: MAPPO {m_sps:.0f} env-steps/s, SB3 PPO through SuperSuit "
                   f"{s_sps:.0f} env-steps/s ({m_sps / s_sps:.1f}x).")
        targets.append(f"- Time to phase-rule-level D ({lvl:.2f} dB, training-time actions, rolling mean of 3 points): "
                       f"MAPPO on the batched core {desc(t_m)}; SB3 PPO with parameter sharing through SuperSuit "
                       f"{desc(t_s)}{extra}. Target >= 5x faster: **{verdict}**.{thr}")
    return targets


def write_training_doc(results: dict, command: str, episodes: int, refined_episodes: int, torch_threads: int,
                       doc: Path) -> None:
    """Write docs/training.md from the study's results ({preset: experiments.training_study.study_preset(...)});
    ``command``: the command line named in the provenance header."""
    L = ["# Training results", "",
         provenance(command, torch_threads) + " One training seed (0) per "
         "algorithm; evaluation on the same held-out episodes for every policy (seed 1000003), deterministic "
         "actions (Beta mean / SB3 deterministic predict). ± is the 95% confidence interval over the "
         f"{episodes} evaluation episodes (not over training seeds: one seed here; see docs/results.md for seeds).",
         "",
         "Scenario: configs/<algo>-<preset>.yaml — moderate Dryden turbulence (W20 = 15.4 m/s) on a 5 m/s mean wind, "
         "position-hold motion, reward `db` = D_dB - M_dB - p0, M on the 4096-direction antipodal Fibonacci "
         "sampler; M refined = RefinedSampler (a lattice set by the aperture + Newton refinement, docs/model.md section 3) at the last step of the first "
         f"{refined_episodes} episodes; M held-out = a randomly rotated 4096-point Fibonacci set at the same step.",
         "",
         "Why gamma = 0: the weights do not change where the UAVs fly or what they observe next, so the problem is a "
         "contextual bandit and any discount has the same optimal policy; gamma = 0 removes the variance of "
         "future rewards from the advantage. Truncation bootstrapping, GAE and the recurrent machinery are still "
         "exercised and tested (tests/test_ppo.py) and matter when gamma > 0.", "", SETUP_NOTE, "", COLUMNS_NOTE, ""]
    nan = float("nan")
    for preset, res in results.items():
        ev = res["eval"]
        L += [f"## {preset}", "", f"![training curves](training_curves_{preset}.png)", "",
              "| policy | D (dB) | M train sampler (dB) | M refined (dB) | M held-out (dB) | reward (db) | recovery fraction | "
              "train env steps | train wall (s) | train env-steps/s | latency (ms/decision) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, s in ev.items():
            tr = res["train"].get(name, {})
            steps, wall = tr.get("env_steps"), tr.get("wall_time_s")
            sps = f"{steps / wall:.0f}" if steps and wall else "-"
            L.append(f"| {name} | {format_mean_ci(s['D_dB'], s['D_dB_ci95'])} | {format_mean_ci(s['M_dB'], s['M_dB_ci95'])} | "
                     f"{format_mean_ci(s.get('M_refined_dB'), s.get('M_refined_dB_ci95', nan))} | "
                     f"{format_mean_ci(s.get('M_heldout_dB'), s.get('M_heldout_dB_ci95', nan))} | "
                     f"{format_mean_ci(s['reward'], s['reward_ci95'], 3)} | "
                     f"{format_mean_ci(s['recovery_fraction'], s['recovery_fraction_ci95'])} | "
                     f"{steps if steps else '-'} | {f'{wall:.0f}' if wall else '-'} | {sps} | "
                     f"{s['latency_ms_per_decision']:.4f} |")
        L.append("")
        L += _targets(res, ev) + [""]
    L += ["## What limits the results", "",
          "- The amplitude-only ceiling: the oracle row is the best any policy can do at each instant with the "
          "calibrated phases (docs/model.md, section 4); under moderate turbulence the UAVs move ~0.9 m RMS, so the phases at the "
          "BS are effectively random and even the oracle stays far below full coherence (9.03 / 12.04 dB).",
          "- Decentralised policies see only their own phase error: the local rule w_i = max(0, cos delta_i) is "
          "close to what a per-UAV policy can reach; going beyond it needs the others' phases (PPO-LA, oracle).",
          "- Budgets: runs are capped by wall time on 2 shared CPU cores; the learning curves show whether a run "
          "had converged when it was stopped.", ""]
    atomic_write_text(doc, "\n".join(L) + "\n")
    print(f"wrote {doc}")
