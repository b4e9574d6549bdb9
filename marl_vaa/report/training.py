"""The training study's page (docs/training.md): provenance, the per-preset tables beside the
fixed policies, and the training curves (the project's one training-curve plot)."""

from __future__ import annotations

from pathlib import Path

from ..experiments.training_study import first_crossing
from ..runio import atomic_write_text
from .plots import training_curves_figure
from .text import format_mean_ci, provenance

SETUP_NOTE = (
    "**Which setup this page measures.** One training seed per algorithm, trained and evaluated on one fixed "
    "scenario (moderate Dryden, 5 m/s mean wind, position hold). The algorithm comparison in "
    "[results_paper.md](results_paper.md) trains on *randomised* wind with 3 seeds and evaluates over 15 scenarios; rankings "
    "differ between the two pages (here PPO-LA and DDPG edge past MAPPO on 8 UAVs) because one fixed wind is an "
    "easier task for the centralised learners. Read results.md (both settings) for rankings, this page for learning curves.")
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


def _ttt_note(ttt: dict | None) -> str:
    """How docs/time_to_target.md measures the time to the phase rule's D, from its JSON (``ttt``; a plain
    pointer without it)."""
    if not ttt:
        return "; [time_to_target.md](time_to_target.md) measures it differently, with deterministic evaluations"
    m = ttt["mappo"]
    there = (f"there MAPPO reached it at {m['env_steps']:,} env steps" if m.get("reached") else
             f"there MAPPO did not reach it within {m['final_env_steps']:,} env steps")
    return (f"; [time_to_target.md](time_to_target.md) measures it differently, with deterministic evaluations on "
            f"{ttt['eval_episodes']} held-out episodes against the phase rule's D on those episodes, and {there}")


def _comparisons(res: dict, ev: dict, ttt: dict | None = None) -> list[str]:
    """The lines under a preset's table: MAPPO and PPO-LA against the phase rule and the oracle, and the time
    of MAPPO and of SB3 PPO through SuperSuit to phase-rule-level D (``ttt``: docs/time_to_target.json)."""
    pr = ev.get("phase_rule")
    lines = []
    if pr and "mappo" in ev:
        m = ev["mappo"]
        dd = m["D_dB"] - pr["D_dB"]
        lines.append(f"- MAPPO against `phase_rule`: mean reward {m['reward']:.3f} vs {pr['reward']:.3f} "
                     f"({'above' if m['reward'] > pr['reward'] else 'below' if m['reward'] < pr['reward'] else 'equal'}); "
                     f"D {m['D_dB']:.2f} vs {pr['D_dB']:.2f} dB ({abs(dd):.2f} dB {'above' if dd >= 0 else 'below'}); "
                     f"recovery fraction {m['recovery_fraction']:.2f} vs {pr['recovery_fraction']:.2f}.")
    if "ppo_la" in ev:
        lines.append(f"- PPO-LA: recovery fraction {ev['ppo_la']['recovery_fraction']:.2f} (oracle 1).")
    if "supersuit_ppo_curve" in res and pr:
        lvl = pr["D_dB"]
        t_m = first_crossing(res["curves"].get("mappo", []), "D_dB", lvl)
        t_s = first_crossing(res["supersuit_ppo_curve"], "D_dB", lvl)
        desc = lambda t: f"{t[1]:.0f} s ({t[0]:.0f} env steps)" if t else "not reached within the budget"  # noqa: E731
        ratio = (t_s[1] / t_m[1]) if (t_m and t_s) else None
        last_s = res["supersuit_ppo_curve"][-1] if res["supersuit_ppo_curve"] else None
        extra = "" if t_s else (f"; SB3+SuperSuit reached D {last_s['D_dB']:.2f} dB after {last_s['wall_time_s']:.0f} s "
                                f"({last_s['env_steps']:.0f} env steps)" if last_s else "")
        if ratio:
            verdict = f"{ratio:.1f}x"
        elif t_m and last_s:
            verdict = (f"not decided by this run: at least {last_s['wall_time_s'] / t_m[1]:.1f}x, since SB3 + SuperSuit "
                       f"had not reached the level when its {last_s['wall_time_s']:.0f} s budget ended")
        else:
            verdict = "not measurable (MAPPO did not reach the level)"
        mappo_rows = res["curves"].get("mappo", [])
        thr = ""
        if mappo_rows and last_s:
            m_sps = mappo_rows[-1]["env_steps"] / mappo_rows[-1]["wall_time_s"]
            s_sps = last_s["env_steps"] / last_s["wall_time_s"]
            thr = (f" Training throughput in the same run: MAPPO {m_sps:.0f} env-steps/s, SB3 PPO through SuperSuit "
                   f"{s_sps:.0f} env-steps/s ({m_sps / s_sps:.1f}x).")
        lines.append(f"- Time to phase-rule-level D ({lvl:.2f} dB, training-time actions, rolling mean of 3 points"
                     f"{_ttt_note(ttt)}): MAPPO on the batched core {desc(t_m)}; SB3 PPO with parameter sharing "
                     f"through SuperSuit {desc(t_s)}{extra}. Ratio of the times to that level: {verdict}.{thr}")
    return lines


def _threads_note(torch_threads: int, minutes: float | None, baseline_minutes: float | None,
                  reliability: dict | None) -> list[str]:
    """Why this page's throughput is not comparable with the other pages (only when it was measured with more
    than one torch thread; ``reliability``: docs/reliability.json, whose threads section says how much slower)."""
    if torch_threads == 1:
        return []
    rows = {(r["algo"], r["threads"]): r for r in (reliability or {}).get("threads", {}).get("data", [])}
    slower = [(label, rows[(a, 1)]["env_steps_per_s"] / rows[(a, 2)]["env_steps_per_s"],
               (rows[(a, 1)]["load"] + rows[(a, 2)]["load"]) / 2)
              for a, label in (("mappo", "MAPPO"), ("ppo_la", "PPO-LA")) if (a, 1) in rows and (a, 2) in rows]
    if slower:
        load = sum(x[2] for x in slower) / len(slower)
        how = (" and ".join(f"{x[1]:.0f}x ({x[0]})" for x in slower)
               + f" slower at a load average of about {load:.0f}")
        how = "a second thread made a training update about " + how
    else:
        how = "a second thread made a training update several times slower"
    caps = (f" ({minutes:g} min recurrent, {baseline_minutes:g} min SB3)"
            if minutes is not None and baseline_minutes is not None else "")
    return [f"**Throughput on this page is not comparable with the other pages.** It was measured with "
            f"{torch_threads} torch threads per process (`--torch-threads {torch_threads}`), where the training "
            "configs, `marl-vaa quickstart` and docs/performance.md use 1: on this shared 2-core machine "
            f"{how} ([reliability.md](reliability.md)). Every run here was stopped by its wall time{caps}, so the "
            "train env steps, train env-steps/s and the seconds to a level below, and through them the D each run "
            "reached, depend on that setting and on the load; the fixed policies' rows do not.", ""]


def _read_json(path: Path) -> dict | None:
    """A JSON file beside the page, or None where it is missing or unreadable."""
    import json

    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def write_training_doc(results: dict, command: str, episodes: int, refined_episodes: int, torch_threads: int,
                       doc: Path, minutes: float | None = None, baseline_minutes: float | None = None) -> None:
    """Write docs/training.md from the study's results ({preset: experiments.training_study.study_preset(...)});
    ``command``: the command line named in the provenance header; ``minutes`` / ``baseline_minutes``: the
    wall-time caps of the recurrent and SB3 runs (min). docs/time_to_target.json and docs/reliability.json
    beside the page, where present, supply the cross-reference and the thread slowdown."""
    L = ["# Training results", "",
         provenance(command, torch_threads) + " One training seed (0) per "
         "algorithm; evaluation on the same held-out episodes for every policy (seed 1000003), deterministic "
         "actions (Beta mean / SB3 deterministic predict). ± is the 95% confidence interval over the "
         f"{episodes} evaluation episodes (not over training seeds: one seed here; see docs/results_paper.md for seeds).",
         "",
         "Scenario: configs/<algo>-<preset>.yaml — moderate Dryden turbulence (W20 = 15.4 m/s) on a 5 m/s mean wind, "
         "position-hold motion, reward `db` = D_dB - M_dB - p0, M on the 4096-direction antipodal Fibonacci "
         "sampler; M refined = RefinedSampler (a lattice set by the aperture + Newton refinement, docs/model.md section 3) at the last step of the first "
         f"{refined_episodes} episodes; M held-out = a randomly rotated 4096-point Fibonacci set at the same step.",
         "",
         "Why gamma = 0: the weights do not change where the UAVs fly or what they observe next, so the problem is a "
         "contextual bandit and any discount has the same optimal policy; gamma = 0 removes the variance of "
         "future rewards from the advantage. Truncation bootstrapping, GAE and the recurrent machinery are still "
         "exercised and tested (tests/test_ppo.py) and matter when gamma > 0.", "", SETUP_NOTE, "", COLUMNS_NOTE, "",
         *_threads_note(torch_threads, minutes, baseline_minutes, _read_json(doc.parent / "reliability.json"))]
    ttt = _read_json(doc.parent / "time_to_target.json")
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
        L += _comparisons(res, ev, ttt if ttt and Path(ttt.get("config", "")).stem.endswith("-" + preset) else None) + [""]
    L += ["## What limits the results", "",
          "- The amplitude-only ceiling: the oracle row is the best any policy can do at each instant with the "
          "calibrated phases (docs/model.md, section 4); under moderate turbulence a UAV moves 0.08 m RMS per 0.5 s "
          "step, 0.8 of a wavelength (delta_i changes by 1.23 rad RMS per step, docs/model.md Appendix A.1), so the "
          "phases at the BS are effectively random and even the oracle stays far below full coherence (9.03 / 12.04 dB).",
          "- Decentralised policies see only their own phase error: the local rule w_i = max(0, cos delta_i) is "
          "close to what a per-UAV policy can reach; going beyond it needs the others' phases (PPO-LA, oracle).",
          "- Budgets: runs are capped by wall time on 2 shared CPU cores; the learning curves show whether a run "
          "had converged when it was stopped.", ""]
    atomic_write_text(doc, "\n".join(L) + "\n")
    print(f"wrote {doc}")
